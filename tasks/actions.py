"""The four macro actions, declared once: their names in the paper's order and their timing (paper section 4).

The simulation's gait (`tasks.gait`), the robot's executor (`tasks.hardware.executor`) and the recordings
(`tasks.rerun_world`) take them from here, and `check_action` is the one rule of what an action is (the dm_control,
gymnasium and vector envs, and the world model's odometry). It needs numpy only, so the robot's side loads no MuJoCo
for it.
The learner (`imitq`), which never imports `tasks`, keeps its own copy of the macro action's length
(`imitq.envs.MACRO_ACTION_S`), and a test holds the two equal.
"""

from typing import Any

import numpy as np

ACTION_NAMES: tuple[str, ...] = ("walk_forward", "walk_backward", "turn_right", "turn_left")
ACTION_DURATION = 3.2  # s: the primitive (the toy's command held)
PAUSE_DURATION = 0.4  # s: standing still after it
MACRO_DURATION = ACTION_DURATION + PAUSE_DURATION  # s: one macro action, one environment step


def check_action(action: Any, *, name: str = "action") -> int:
    """`action` as an int, or ValueError naming `name`: the one rule of the dm_control, gymnasium and vector envs, and
    of the world model's odometry.

    An int, a numpy integer or a 0-d integer array in [0, 4), what the tasks' `action_spec` (an int64 `DiscreteArray`)
    describes and gymnasium's `Discrete(4).contains` accepts; a float, even 2.0, is refused, as `Discrete` refuses it,
    and so is a bool, which `Discrete.contains` would take for 0 or 1."""
    is_int = isinstance(action, int | np.integer) or (
        isinstance(action, np.ndarray) and action.shape == () and np.issubdtype(action.dtype, np.integer))
    if isinstance(action, bool) or not is_int or not 0 <= int(action) < len(ACTION_NAMES):
        raise ValueError(f"{name} must be an int in [0, {len(ACTION_NAMES)}) ({', '.join(ACTION_NAMES)}), got {action!r}")
    return int(action)


def check_actions(actions: Any, n: int) -> np.ndarray:
    """`n` actions (a vector env's batch) as an int64 array, or ValueError naming the first bad element, actions[i]."""
    a = np.asarray(actions)
    if a.shape != (n,):
        raise ValueError(f"step: expected {n} actions, got shape {a.shape}")
    if isinstance(actions, list | tuple):  # each element by the one rule: numpy reads [0, True] as ints, [0, 2.0] floats
        return np.array([check_action(v, name=f"actions[{i}]") for i, v in enumerate(actions)], dtype=np.int64)
    if np.issubdtype(a.dtype, np.integer) and bool(((a >= 0) & (a < len(ACTION_NAMES))).all()):
        return a.astype(np.int64)  # the usual batch, at once; anything else is looked at element by element below
    if a.dtype != object and not np.issubdtype(a.dtype, np.integer):
        # A float array's elements are all floats, so the first one says little: name the first that is no action at
        # all (nan, 1.7, 9), or else say the whole array needs casting.
        for i, value in enumerate(a.tolist()):
            if not (isinstance(value, int | float) and not isinstance(value, bool) and float(value).is_integer()
                    and 0 <= value < len(ACTION_NAMES)):
                raise ValueError(f"actions[{i}] must be an int in [0, {len(ACTION_NAMES)}) "
                                 f"({', '.join(ACTION_NAMES)}), got {value!r} (in a {a.dtype} array)")
        raise ValueError(f"actions must be ints in [0, {len(ACTION_NAMES)}), got a {a.dtype} array {a.tolist()}; "
                         "cast it with .astype(int)")
    return np.array([check_action(a[i], name=f"actions[{i}]")
                     for i in range(n)], dtype=np.int64)
