"""The world the learner runs in: the only imitq module that knows `tasks` (imported lazily, by the CLI layer only).

It turns the soccer observation contract (`tasks.state`) into a plain `StateSpec`, names the simulated tasks, and
builds the robot environment, the hand-coded teacher and the keyboard teacher. Nothing here is imported by
`import imitq` or by the learner's core modules.
"""

from __future__ import annotations

from typing import Any

from imitq.features import StateSpec

# The world's tasks as `tasks.TASK_NAMES` names them (tested equal): here, so that the command line lists them without
# importing the world.
SCORING_TASK, TRAINING_TASK = "scoring_test", "training"
TASK_NAMES = (SCORING_TASK, TRAINING_TASK)


class WorldError(Exception):
    """A part of the world that is not available (an optional extra missing): one line for the user."""


def soccer_state_spec() -> StateSpec:
    """The imitq StateSpec of the soccer state (from tasks.state, plain data)."""
    from tasks import state as S  # noqa: N812

    return StateSpec(S.STATE_NAMES, S.STATE_LOW, S.STATE_HIGH, S.INDEX_GROUPS, S.MIRROR_PERM, S.MIRROR_SIGN,
                     S.MIRROR_HALF_INDEX)


def perception_modes() -> tuple[str, ...]:
    """The simulation's perception modes (tasks.soccer.PERCEPTION_MODES), the default first."""
    from tasks.soccer import PERCEPTION_MODES

    return tuple(PERCEPTION_MODES)


def start_poses() -> tuple[str, ...]:
    """The simulation's start poses (tasks.soccer.START_POSES), the default first."""
    from tasks.soccer import START_POSES

    return tuple(START_POSES)


def action_names() -> tuple[str, ...]:
    """The soccer world's actions, in the envs' order (tasks.actions)."""
    from tasks.actions import ACTION_NAMES

    return tuple(ACTION_NAMES)


def sim_ids() -> tuple[str, str]:
    """The gymnasium ids of the simulated training and scoring tasks."""
    from imitq.experiment import SCORING_ID, TRAINING_ID

    return TRAINING_ID, SCORING_ID


def sim_env_options(perception: str | None = None, variation: str | None = None,
                    start_pose: str | None = None, gait: str | None = None,
                    odometry: str | None = None) -> dict[str, Any]:
    """The simulated envs' keywords for `--perception MODE`, `--variation NAME|FILE`, `--start-pose`, `--gait FILE`
    and `--odometry FILE`, checked, as plain data.

    The variation, the gait and the odometry are resolved to their fields (`tasks.variation.Variation`,
    `tasks.gait.GaitParams`, the world model's table), so a run's config.json, its policy file and a teacher dataset
    record exactly the conditions they came from. Ground truth, nominal physics, a given start pose, the default gait
    and the model's odometry add nothing.
    """
    opts: dict[str, Any] = {}
    if perception is not None:
        from tasks.soccer import PERCEPTION_MODES

        if perception not in PERCEPTION_MODES:
            raise WorldError(f"--perception: expected one of {', '.join(PERCEPTION_MODES)} in the simulation "
                             f"(camera:DEVICE?calib=FILE is for --robot), got {perception!r}")
        if perception != PERCEPTION_MODES[0]:  # the default adds nothing
            opts["perception"] = perception
    if variation is not None:
        from dataclasses import asdict

        from tasks.variation import Variation, load_variation

        try:
            fields = asdict(load_variation(variation))
        except ValueError as exc:
            raise WorldError(f"--variation: {exc}") from exc
        if fields != asdict(Variation()):
            opts["variation"] = fields
    if start_pose is not None:
        from tasks.soccer import PERCEPTION_MODES, START_POSES, check_start_pose
        from tasks.variation import Variation

        if start_pose not in START_POSES:  # in the command line's words, as --perception
            raise WorldError(f"--start-pose: expected one of {', '.join(START_POSES)}, got {start_pose!r}")
        try:
            check_start_pose(start_pose, opts.get("perception", PERCEPTION_MODES[0]),
                             Variation.coerce(opts.get("variation")))
        except ValueError as exc:
            raise WorldError(f"--start-pose: {exc}") from exc
        if start_pose != START_POSES[0]:
            opts["start_pose"] = start_pose
    if gait is not None:
        from dataclasses import asdict

        from tasks.gait import GaitParams

        try:
            params = GaitParams.from_json(gait)
        except ValueError as exc:
            raise WorldError(f"--gait: {exc}") from exc
        if params != GaitParams():
            opts["gait_params"] = asdict(params)
    if odometry is not None:
        from tasks.hardware.calibrate import load_odometry
        from tasks.hardware.errors import CalibrationError
        from tasks.perception.world_model import odometry_as_data

        if not keeps_world_model(opts):
            raise WorldError("--odometry is the world model's motion model: in the simulation it needs --perception "
                             "camera (or a noise variation)")
        try:
            opts["odometry"] = odometry_as_data(load_odometry(odometry))
        except CalibrationError as exc:
            raise WorldError(f"--odometry: {exc}") from exc
    return opts


def keeps_world_model(opts: dict[str, Any]) -> bool:
    """Whether the simulated task of these `sim_env_options` keeps a belief (`tasks.soccer.has_world_model`)."""
    from tasks.soccer import PERCEPTION_MODES, has_world_model
    from tasks.variation import Variation

    return has_world_model(opts.get("perception", PERCEPTION_MODES[0]), Variation.coerce(opts.get("variation")))


def robot_env(url: str, task: str, perception: str | None = None, tracker: str | None = None,
              odometry: str | None = None) -> Any:
    """The robot at `url` as a dm_env (`tasks.hardware.make_robot_env`); `perception` "camera:DEVICE?calib=FILE"
    and `tracker` "overhead:SOURCE?calib=FILE" measure the state, so nobody types during an episode; `odometry` (a
    calibration file) is the world model's motion model."""
    try:
        from tasks.hardware import make_robot_env
    except ImportError as exc:
        raise WorldError(f"--robot needs tasks.hardware.make_robot_env, which is not available ({exc})") from exc
    from tasks.hardware import makes_world_model

    if odometry is not None and not makes_world_model(perception):  # in the command line's words, before any device
        raise WorldError("--odometry is the motion model of the head camera's world model: with --robot it needs "
                         "--perception camera:DEVICE?calib=FILE")
    return make_robot_env(url, task=task, perception=perception, tracker=tracker, odometry=odometry)


def trial_progress() -> Any:
    """The robot protocol's per-trial progress line (trial, success rate, battery time)."""
    from imitq.callbacks import Hooks
    from tasks.hardware.progress import TrialProgress

    return Hooks(TrialProgress())


def hand_coded() -> Any:
    try:
        from tasks.behaviors import HandCodedPolicy
    except ImportError as exc:
        raise WorldError(f"the hand-coded behaviour (tasks.behaviors.HandCodedPolicy) is not available ({exc})") from exc
    return HandCodedPolicy()


def keyboard_teacher() -> Any:
    try:
        from tasks.hardware.teleop import KeyboardTeacher
    except ImportError as exc:
        raise WorldError(f"--teacher keyboard needs tasks.hardware.teleop.KeyboardTeacher ({exc})") from exc
    return KeyboardTeacher()


def world_logger() -> Any:
    try:
        from tasks.rerun_world import WorldLogger
    except ImportError as exc:
        raise WorldError(f"--rerun needs tasks.rerun_world.WorldLogger, which is not available ({exc})") from exc
    return WorldLogger()
