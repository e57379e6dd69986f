"""The four macro actions, declared once: their names in the paper's order and their timing (paper section 4).

The simulation's gait (`tasks.gait`), the robot's executor (`tasks.hardware.executor`) and the recordings
(`tasks.rerun_world`) take them from here; this module imports nothing, so the robot's side needs no MuJoCo for it.
The learner (`imitq`), which never imports `tasks`, keeps its own copy of the macro action's length
(`imitq.envs.MACRO_ACTION_S`), and a test holds the two equal.
"""

ACTION_NAMES: tuple[str, ...] = ("walk_forward", "walk_backward", "turn_right", "turn_left")
ACTION_DURATION = 3.2  # s: the primitive (the toy's command held)
PAUSE_DURATION = 0.4  # s: standing still after it
MACRO_DURATION = ACTION_DURATION + PAUSE_DURATION  # s: one macro action, one environment step
