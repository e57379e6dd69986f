"""RoboSapien soccer: the MJCF world, gait primitives, dm-control tasks and gymnasium envs.

`import tasks` is light: it registers the gymnasium ids and exposes the state contract; MuJoCo and the rest of
dm_control load with the first `tasks.load(...)` or `gymnasium.make(...)`. Only dm_control's render module is imported
now, so that its GL backend choice is deferred: no GL backend is chosen and no GL context is made before the first
rendered frame (`tasks/gl.py` says why).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from tasks import gl

gl.defer_dm_control_renderer()  # before anything imports dm_control.mujoco, which would open an EGL display

from tasks.state import (  # noqa: E402
    INDEX,
    INDEX_GROUPS,
    MINIMAL_REPRESENTATIONS,
    MIRROR_HALF_INDEX,
    MIRROR_PERM,
    MIRROR_SIGN,
    STATE_DIM,
    STATE_HIGH,
    STATE_LOW,
    STATE_NAMES,
    compute_state,
    mirror,
)

TASK_NAMES = ("scoring_test", "training")
GYM_IDS = {"scoring_test": "RoboSapien/ScoringTest-v0", "training": "RoboSapien/Training-v0"}


def load(name: str, *, seed: int | None = None, **task_kwargs: Any):
    """Build a task as a `dm_control.rl.control.Environment` (one step = one 3.6 s macro action).

    `task_kwargs` go to the task factory: `variation` (a `tasks.variation.Variation`, a dict of its fields, a preset
    name of `tasks.variation.PRESETS` or a JSON file), `variation_draw` ("uniform", or "extremes" for stress tests),
    `perception` ("ground_truth" or "camera": the head camera and the world model), `start_pose` ("given", or
    "unknown": the world model starts without the robot's pose and a ready phase turns the robot until it is
    localised), `odometry` (the world model's motion model: a robot's calibration as
    `tasks.hardware.calibrate.load_odometry` gives it, or its plain data; by default the model's table), `gait_params`,
    `field`, `time_limit`, `xml_path`, and `position` for the scoring test.
    """
    if name not in TASK_NAMES:
        raise ValueError(f"unknown task {name!r}; expected one of {list(TASK_NAMES)}")
    from tasks import soccer

    soccer.check_task_arguments(name, task_kwargs, where=f"tasks.load({name!r})",
                                accepted=soccer.task_arguments(name),
                                task_label={n: repr(n) for n in TASK_NAMES})
    if seed is not None and not isinstance(seed, np.random.RandomState):  # a RandomState is the caller's own stream
        seed = soccer.check_seed(seed)
    return soccer.SUITE[name](seed=seed, **task_kwargs)


for _name, _id in GYM_IDS.items():
    if _id not in gym.registry:
        # make_vec(..., vectorization_mode="vector_entry_point") (make_vec's default then) batches the worlds' physics
        gym.register(id=_id, entry_point="tasks.gym_env:SoccerEnv", vector_entry_point="tasks.batch:SoccerVectorEnv",
                     kwargs={"task": _name})

__all__ = [
    "GYM_IDS", "INDEX", "INDEX_GROUPS", "MINIMAL_REPRESENTATIONS", "MIRROR_HALF_INDEX", "MIRROR_PERM", "MIRROR_SIGN",
    "STATE_DIM", "STATE_HIGH", "STATE_LOW", "STATE_NAMES", "TASK_NAMES", "compute_state", "load", "mirror",
]
