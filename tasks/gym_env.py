"""Gymnasium wrapper of the soccer tasks: `RoboSapien/ScoringTest-v0` and `RoboSapien/Training-v0`."""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
from typing import Any

import gymnasium as gym
import numpy as np

from tasks import GYM_IDS, gl, soccer
from tasks import state as state_lib
from tasks.field import OBSERVATION_REACH
from tasks.gait import ACTION_NAMES, MACRO_DURATION, check_action


class SoccerEnv(gym.Env):
    """RoboSapien dribbles a ball into the empty opponent goal by walking into it (paper §6-7).

    One step is one macro action: 3.2 s of open-loop gait and a 0.4 s pause, simulated in MuJoCo.

    ## Action space: `Discrete(4)`

    An action is an int (a Python or numpy integer), as `Discrete.contains` has it: a float, even 2.0, is refused, in
    this env, in `tasks.batch.SoccerVectorEnv` (which names the first bad element, `actions[i]`) and in the dm_control
    env of `tasks.load` (`tasks.actions.check_action` is the one rule).

    | action | name          | effect (nominal, per action; see models/robosapien/README.md) |
    |--------|---------------|----------------------------------------------------------------|
    | 0      | walk_forward  | about 10-15 cm forward                                         |
    | 1      | walk_backward | about 6-12 cm backward                                         |
    | 2      | turn_right    | about 20-40 degrees clockwise                                  |
    | 3      | turn_left     | about 20-40 degrees counter-clockwise                          |

    ## Observation space: `Box(27,)` float64

    The paper's redundant state (table in `tasks/state.py`): 0 ball_angle, 1 ball_dist, 2 left_post_angle,
    3 right_post_angle, 4 goal_dist, 5 goal_angle, 6-7 post distances, 8-15 egocentric x/y of ball, goal centre and posts,
    16-18 robot x, y, heading, 19-20 ball x, y, 21 sqrt_ball_dist, 22 sqrt_goal_dist, 23 ball_goal_dist,
    24 ball_goal_angle, 25 goal_aperture, 26 approach_angle. Distances in m, angles in rad. Bounds are the feature
    ranges `tasks.state.STATE_LOW/HIGH`, widened to +-`tasks.field.OBSERVATION_REACH` where a value can leave them (the
    robot may walk off the pitch; the field's size and the time limit, at most `tasks.soccer.TIME_LIMIT_MAX`, are capped
    to keep it there).

    ## Rewards

    | event                                  | reward | episode ends      | info["outcome"] |
    |----------------------------------------|--------|-------------------|-----------------|
    | each action                            | -1     | no                | None            |
    | ball entirely inside the opponent goal | +1000  | terminated        | "success"       |
    | ball entirely outside the field        | -400   | terminated        | "failure"       |
    | trunk tilts more than 45 degrees       | -400   | terminated        | "fall"          |
    | 300 s of simulated time (84 actions)   | 0      | truncated         | "timeout"       |

    The time-out ends the first action that ends at or after 300 s: the 84th, at 302.4 s.

    A terminal step's reward adds the event's reward to the action's -1.

    ## Starting state

    `ScoringTest-v0`: the robot on the centre circle's far point facing the goal, the ball at one of ten fixed points on
    the goal-side half of the circle; consecutive resets cycle through them, `reset(options={"position": k})` picks k,
    and a reset with a seed restarts the cycle at the position the env was made with (`gymnasium.make(...,
    position=k)`, else 0). `Training-v0`: random situations (see `tasks/soccer.py`).

    ## Info

    `outcome`, `sim_time` (s), `action_name`, and `position` (scoring test).

    ## Arguments

    `gymnasium.make("RoboSapien/ScoringTest-v0", render_mode="rgb_array", variation={...}, width=320, height=240,
    camera="overview")`; `variation` is a `tasks.variation.Variation`, a dict of its fields, a preset's name or a JSON
    file (`tasks.variation.load_variation`). The other keywords of
    `tasks.load` go to the task too (`perception`, `start_pose`, ..., and `position`, the scoring test's first position).

    ## Rendering

    `render_mode="rgb_array"`: `render()` returns the camera's frame, (height, width, 3) uint8, offscreen; width and
    height are at most the model's offscreen framebuffer (`<visual><global offwidth="640" offheight="480">`).
    `render_mode="human"`: MuJoCo's passive viewer opens at `reset()` and shows the world after every macro action
    (`render()` returns None). Without a display, or with one that cannot be opened (`make` tries it in a child process),
    `make` raises `HumanRenderUnavailable`, naming `rgb_array` and rerun.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 1.0 / MACRO_DURATION}

    def __init__(self, task: str = "scoring_test", *, render_mode: str | None = None,
                 variation: dict[str, float] | None = None, time_limit: float = soccer.TIME_LIMIT,
                 width: int = 320, height: int = 240, camera: str = "overview", **task_kwargs: Any) -> None:
        if task not in soccer.SUITE:
            raise ValueError(f"unknown task {task!r}; expected one of {sorted(soccer.SUITE)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if render_mode == "human":
            _require_display()
        for key, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{key} must be a positive number of pixels, got {value!r}")
        if "seed" in task_kwargs:  # the factory's seed is taken: gymnasium seeds at reset
            raise ValueError(f"{GYM_IDS[task]}: seed is not an argument of gymnasium.make; seed the env with "
                             "env.reset(seed=...)")
        own = {p for p in inspect.signature(SoccerEnv.__init__).parameters if p not in ("self", "task", "task_kwargs")}
        soccer.check_task_arguments(task, task_kwargs, where=GYM_IDS[task], task_label=GYM_IDS,
                                    accepted=own | soccer.task_arguments(task) - {"seed"})
        self._env = soccer.SUITE[task](seed=None, time_limit=time_limit, variation=variation, **task_kwargs)
        # Frames come from the model's offscreen buffer, which mujoco.Renderer refuses to outgrow; checked here so the
        # error comes at make and names the argument, not at the first render() in MuJoCo's words.
        if render_mode == "rgb_array":
            vis = self._env.physics.model.vis.global_
            for key, value, limit, attr in (("width", width, vis.offwidth, "offwidth"),
                                            ("height", height, vis.offheight, "offheight")):
                if value > limit:
                    raise ValueError(f"{key} must be at most {limit} pixels, the model's offscreen framebuffer {key} "
                                     f"(its <visual><global {attr}=...> sets it), got {value}")
        cameras = [self._env.physics.model.camera(i).name for i in range(self._env.physics.model.ncam)]
        if camera not in cameras:
            raise ValueError(f"camera must be one of the scene's cameras {cameras}, got {camera!r}")
        self.render_mode = render_mode
        self._render_size = (int(height), int(width))
        self._camera = camera
        self._renderer = None
        self._viewer = None  # mujoco.viewer.Handle, for render_mode="human"
        self.action_space = gym.spaces.Discrete(len(ACTION_NAMES))
        self.observation_space = gym.spaces.Box(low=_OBS_LOW, high=_OBS_HIGH, dtype=np.float64)
        self._needs_reset = True

    @property
    def dm_env(self):
        """The wrapped dm_control Environment."""
        return self._env

    @property
    def physics(self) -> soccer.SoccerPhysics:
        return self._env.physics

    @property
    def task(self) -> soccer.SoccerTask:
        return self._env.task

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        task = self._env.task
        # Every option is checked before anything changes: a refused reset leaves the env as it was.
        options = dict(options or {})
        position = options.pop("position", None)
        if options:
            raise ValueError(f"unknown reset option(s) {sorted(options)}; expected 'position'")
        if position is not None:
            if not isinstance(task, soccer.ScoringTest):
                raise ValueError("reset option 'position' is only for RoboSapien/ScoringTest-v0")
            position = soccer.ScoringTest.checked_position(position)
        if seed is not None:  # gymnasium takes any int, the task's RandomState only 32 bits
            seed = soccer.check_seed(seed)
        super().reset(seed=seed)
        if seed is not None:
            task.reseed(seed)  # the task owns its RNG (and the scoring cycle): a seeded reset repeats
        if position is not None:
            task.select_position(position)
        ts = self._env.reset()
        self._needs_reset = False
        if self.render_mode == "human":
            self.render()
        return ts.observation["state"].copy(), self._info(None)

    def step(self, action):
        if self._needs_reset:  # dm_control would reset silently here, using up a situation and random draws
            raise gym.error.ResetNeeded("call reset() first: the episode has ended, or has not started")
        action = check_action(action)
        ts = self._env.step(action)
        self._needs_reset = ts.last()
        outcome = self._env.task.outcome if ts.last() else None
        terminated = bool(ts.last() and ts.discount == 0.0)
        truncated = bool(ts.last() and not terminated)
        info = self._info(action)
        info["outcome"] = outcome
        if self.render_mode == "human":
            self.render()
        return ts.observation["state"].copy(), float(ts.reward), terminated, truncated, info

    def _info(self, action: int | None) -> dict[str, Any]:
        info: dict[str, Any] = {"outcome": None, "sim_time": float(self._env.physics.data.time),
                                "action_name": None if action is None else ACTION_NAMES[action]}
        if isinstance(self._env.task, soccer.ScoringTest):
            info["position"] = self._env.task.position
        return info

    def render(self):
        if self.render_mode == "human":
            self._show()
            return None
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = gl.renderer(self._env.physics.model.ptr, *self._render_size)
        self._renderer.update_scene(self._env.physics.data.ptr, camera=self._camera)
        return self._renderer.render()

    def _show(self) -> None:
        if self._viewer is None:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self._env.physics.model.ptr, self._env.physics.data.ptr)
        if self._viewer.is_running():  # a window the user closed stays closed; the episode goes on
            self._viewer.sync()

    def close(self) -> None:
        self._env.close()  # the task's head camera, in camera perception
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __del__(self) -> None:
        # A viewer window belongs to its env: an env dropped without close() (gymnasium's check_env does that) must not
        # leave its window and GL thread behind.
        try:
            self.close()
        except Exception:  # at interpreter exit the viewer's modules may be gone already
            pass


class HumanRenderUnavailable(RuntimeError):
    """render_mode="human" was asked for where no window can open."""


_NO_WINDOW_ALTERNATIVES = (
    "use render_mode='rgb_array' (env.render() returns the frames), or record an episode for rerun and view it "
    "elsewhere: python -m tasks.rerun_world --out episode.rrd, then rerun episode.rrd")
_DISPLAY_PROBE = ("import glfw, sys; glfw.set_error_callback(lambda code, text: print(text.decode(errors='replace'), "
                  "file=sys.stderr)); sys.exit(0 if glfw.init() else 1)")
_DISPLAY_PROBE_TIMEOUT = 10.0  # seconds; a display that does not answer in that time would not show a viewer either


def _require_display() -> None:
    if sys.platform.startswith(("linux", "freebsd", "openbsd")) and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise HumanRenderUnavailable(
            "render_mode='human' needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set). Without one, "
            + _NO_WINDOW_ALTERNATIVES)
    # A display that is named but cannot be opened (a stale DISPLAY, a stopped X server) would end the interpreter:
    # the viewer's GLFW prints "could not initialize GLFW" and exits, with no Python exception. So GLFW is tried first
    # in a child process (about 0.1 s), where that failure is only an exit status.
    try:
        probe = subprocess.run([sys.executable, "-c", _DISPLAY_PROBE], capture_output=True, text=True,
                               timeout=_DISPLAY_PROBE_TIMEOUT)
    except subprocess.TimeoutExpired:
        reason = f"GLFW did not open the display within {_DISPLAY_PROBE_TIMEOUT:g} s"
    else:
        if probe.returncode == 0:
            return
        lines = [line.strip() for line in probe.stderr.splitlines() if line.strip()]
        reason = f"GLFW could not open it ({lines[-1]})" if lines else "GLFW could not open it"
    shown = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or "the default display"
    raise HumanRenderUnavailable(f"render_mode='human' needs a display, and {shown!r} cannot be opened: {reason}. "
                                 f"Without one, {_NO_WINDOW_ALTERNATIVES}")


def _observation_bounds() -> tuple[np.ndarray, np.ndarray]:
    # Positions and distances can leave the feature ranges (nothing stops the robot walking off the carpet), but not
    # beyond the reach: FieldParams keeps a field within part of it, and soccer.TIME_LIMIT_MAX keeps the robot's walk
    # within the rest. Angles keep their ranges.
    low, high = state_lib.STATE_LOW.copy(), state_lib.STATE_HIGH.copy()
    for i, name in enumerate(state_lib.STATE_NAMES):
        if name.startswith("sqrt"):
            high[i] = np.sqrt(OBSERVATION_REACH)
        elif name.endswith("dist"):
            high[i] = OBSERVATION_REACH
        elif not name.endswith(("angle", "heading", "aperture")):
            low[i], high[i] = -OBSERVATION_REACH, OBSERVATION_REACH
    return low, high


_OBS_LOW, _OBS_HIGH = _observation_bounds()


def make_vector_env(task: str = "training", num_envs: int = 2, *, backend: str = "rollout", nthread: int = 2,
                    **kwargs: Any) -> gym.vector.VectorEnv:
    """Several worlds at once, using several cores.

    `backend="rollout"` (default): `tasks.batch.SoccerVectorEnv`, all worlds' macro actions in one multi-threaded
    `mujoco.rollout` call. `backend="async"`: gymnasium's AsyncVectorEnv, one process per world, forked; started
    fresh (`spawn`, so a script needs its `if __name__ == "__main__":`) where this process has rendered or run camera
    perception already: a process forked from one holding an EGL context hangs in its first render, without an error.
    """
    if backend == "rollout":
        from tasks.batch import SoccerVectorEnv

        return SoccerVectorEnv(task, num_envs, nthread=nthread, **kwargs)
    if backend == "async":
        from tasks.gl import holds_gl_context

        return gym.vector.AsyncVectorEnv([lambda: SoccerEnv(task, **kwargs) for _ in range(num_envs)],
                                         context="spawn" if holds_gl_context() else None)
    raise ValueError(f"backend must be 'rollout' or 'async', got {backend!r}")
