"""RoboSapien soccer tasks: dribble the ball into the empty goal (paper §6-7).

One environment step is one macro action of 3.6 s (3.2 s of gait, 0.4 s pause), run natively with `mujoco.rollout`.

| event                                 | reward | ends the episode as                           |
|---------------------------------------|--------|-----------------------------------------------|
| each action                           | -1     | (continues)                                   |
| ball entirely inside the opponent goal| +1000  | success (discount 0)                          |
| ball entirely outside the field       | -400   | failure (discount 0)                          |
| trunk tilts more than 45 degrees      | -400   | fall (discount 0)                             |
| 300 s of simulated time               | 0      | time-out: LAST with discount 1                |

A terminal step's reward is the action's -1 plus the event's reward (999 or -401). Events are checked at 50 Hz along
the macro action's trajectory, and the first one wins.
"""

from __future__ import annotations

import collections
import inspect
import math
from pathlib import Path
from typing import Any

import numpy as np
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers
from dm_env import specs

from robosapien_io.args import SEED_MAX
from robosapien_io.checks import finite_number
from tasks import gait, rules
from tasks import state as state_lib
from tasks.assets import models_dir
from tasks.field import FIELD_DIAGONAL_MAX, OBSERVATION_REACH, FieldParams, field_xml
from tasks.physics import MacroRunner, SoccerPhysics
from tasks.rules import EVENT_REWARD, STEP_REWARD, TIME_LIMIT  # noqa: F401  (public here: tasks.soccer.TIME_LIMIT)
from tasks.variation import PhysicsScaler, Variation, check_draw, draw_scale

# -- constants ---------------------------------------------------------------------------------------------------------
# m: the most the robot's trunk moves in one macro action, with room to spare: walk_forward's 12.6 cm nominal
# (models/robosapien/README.md, primitive table), 14 cm at the slowest gait timing; at most 18.6 cm over 4,078 actions
# of training episodes at the variation box's corners, 14.1 cm over 1,200 nominal ones (`python
# benchmarks/bench_stress.py --episodes 340 --actions 12 --baseline 100`, 2026-12-18; tests/test_physics_stress.py).
# An assumption for other `gait_params`: a tuned gait (tasks.sim2real fits a real robot's 10-20 cm) stays within it.
WALK_PER_ACTION_MAX = 0.3
# s: the longest episode. Nothing stops the robot walking off the carpet along the floor plane, and an observation
# holds where it is; the observation space bounds that by OBSERVATION_REACH, leaving the robot what a field does not
# take (tasks.field). So the time limit is capped at what the robot can walk in that, rather than the bounds widened
# with it: one space, declared once, serves every env (vector envs and datasets need one), and the cap derives from it.
TIME_LIMIT_MAX = math.floor((OBSERVATION_REACH - FIELD_DIAGONAL_MAX) / WALK_PER_ACTION_MAX) * gait.MACRO_DURATION
FALL_TILT = math.radians(45.0)
NUM_ACTIONS = len(gait.ACTION_NAMES)
OUTCOMES = ("success", "failure", "fall", "timeout")
# Where observations come from: the simulator's ground truth, or detections in rendered head-camera frames.
PERCEPTION_MODES = ("ground_truth", "camera")
# What the world model knows of the robot's start: the pose it was put down at (a referee's), or nothing, so that a
# ready phase turns the robot until it is localised, as the robot environment does for a robot put down anywhere.
START_POSES = ("given", "unknown")

# The scoring test (paper §6): the robot on the centre circle's point farthest from the opponent goal, facing it; the
# ball at one of ten points spread evenly over the goal-side half of the circle, at these angles (deg, from +x).
SCORING_BALL_ANGLES_DEG = tuple(-90.0 + 180.0 * (k + 0.5) / 10 for k in range(10))  # -81, -63, ..., 81


def has_world_model(perception: str, variation: Variation) -> bool:
    """Whether the task keeps a belief (`tasks.perception.world_model.WorldModel`): camera perception and noisy
    measurements do, the exact state does not."""
    return perception == "camera" or bool(variation.position_noise or variation.heading_noise)


def check_start_pose(start_pose: str, perception: str, variation: Variation) -> None:
    """ValueError unless `start_pose` is one of START_POSES and, where "unknown", something holds a belief."""
    if start_pose not in START_POSES:
        raise ValueError(f"start_pose must be one of {', '.join(START_POSES)}, got {start_pose!r}")
    if start_pose == "unknown" and not has_world_model(perception, variation):
        raise ValueError("start_pose='unknown' needs a world model: perception='camera', or a variation with "
                         "position_noise or heading_noise")


def _check_odometry(odometry: Any, perception: str, variation: Variation) -> Any:
    """`odometry` (a table, or its plain data as a run's config.json holds it) checked; None: the model's own."""
    if odometry is None:
        return None
    if not has_world_model(perception, variation):
        raise ValueError("odometry is the world model's motion model: it needs perception='camera', or a variation "
                         "with position_noise or heading_noise")
    from tasks.perception.world_model import checked_odometry

    return checked_odometry(odometry)


def scoring_situation(field: FieldParams, k: int) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """The scoring test's position k: the robot's start pose (x, y, heading) and the ball's (x, y), field frame."""
    rad = field.centre_circle_radius
    phi = math.radians(SCORING_BALL_ANGLES_DEG[k])
    return (-rad, 0.0, 0.0), (rad * math.cos(phi), rad * math.sin(phi))


# Training situations: ball uniform in this box (m), robot at a uniform bearing 0.35-1.5 m from the ball, any heading.
TRAINING_BALL_X = (-1.0, 1.8)
TRAINING_BALL_Y = (-1.2, 1.2)
TRAINING_ROBOT_DIST = (0.35, 1.5)
TRAINING_ROBOT_BOX = 0.25  # m: the robot stays at least this far inside the carpet's edge

SUITE = containers.TaggedTasks()


# -- model -------------------------------------------------------------------------------------------------------------
def get_model_and_assets(field: FieldParams | None = None) -> tuple[str, dict[str, bytes]]:
    """Scene MJCF text and its included files. A non-default `field` is generated in memory."""
    root = models_dir()
    assets = {
        "robosapien/robosapien.xml": (root / "robosapien" / "robosapien.xml").read_bytes(),
        "field/field.xml": (root / "field" / "field.xml").read_bytes()
        if field is None or field == FieldParams()
        else field_xml(field).encode(),
    }
    return (root / "scene.xml").read_text(), assets


# The named elements every task looks up (SoccerPhysics and its `home` keyframe), besides the gait's actuators: a
# scene lacking one would fail later, at a reset or a step, in MuJoCo's words and without the file's name. The head
# camera is camera perception's alone, which names it when a scene lacks it.
REQUIRED_ELEMENTS: dict[str, tuple[str, ...]] = {
    "body": ("trunk", "ball"),
    "joint": ("root", "ball_root"),
    "geom": ("ball",),
    "site": ("opponent_goal_left_post", "opponent_goal_right_post"),
    "key": ("home",),
}


def load_physics(xml_path: str | Path | None = None, field: FieldParams | None = None) -> SoccerPhysics:
    """Physics of the soccer scene, or of another MJCF file holding the same named elements (REQUIRED_ELEMENTS)."""
    _check_field(field)
    if xml_path is None:
        return SoccerPhysics.from_xml_string(*get_model_and_assets(field))
    path = Path(xml_path)
    if not path.is_file():
        raise FileNotFoundError(f"MJCF file not found: {path}")
    try:
        physics = SoccerPhysics.from_xml_path(str(path))
    except Exception as err:  # mujoco raises a bare ValueError with the parser's message
        raise ValueError(f"malformed MJCF {path}: {err}") from err
    model = physics.model.ptr
    missing = []
    for kind, names in REQUIRED_ELEMENTS.items():
        for name in names:
            try:
                getattr(model, kind)(name)
            except KeyError:
                missing.append(f"{kind} {name!r}")
    try:
        gait.neutral_ctrl(model)  # the gait's actuators, by its own rule (a prefix of an attached robot allowed)
    except ValueError:
        missing.append(f"the actuators {', '.join(gait.ACTUATOR_NAMES)}")
    if missing:
        raise ValueError(f"MJCF {path} is not a soccer scene: it lacks {', '.join(missing)} (the tasks need the "
                         "robot, the ball and the goals by these names, as models/scene.xml has them)")
    return physics


def _check_field(field: Any) -> None:
    if field is not None and not isinstance(field, FieldParams):
        raise ValueError(f"field must be a tasks.field.FieldParams, got {type(field).__name__}")


# -- factories ---------------------------------------------------------------------------------------------------------
class _Environment(control.Environment):
    """dm_control's Environment, whose close() (a no-op there) releases what the task holds: the head camera's GL
    context and renderer, about 25 MB each."""

    def close(self) -> None:
        self.task.close()


def _environment(task: SoccerTask, physics: SoccerPhysics) -> control.Environment:
    # One control step is one macro action: the task's before_step runs all but the last physics step natively. The
    # task, not the Environment, applies the time limit: dm_control counts physics steps and would let a time-out
    # mask a goal scored in the last action.
    return _Environment(physics, task, n_sub_steps=1)


@SUITE.add("benchmarking")
def scoring_test(seed: int | np.random.RandomState | None = None, *, time_limit: float = TIME_LIMIT,
                 xml_path: str | Path | None = None, field: FieldParams | None = None, **task_kwargs: Any,
                 ) -> control.Environment:
    """The paper's scoring test: ten fixed ball positions, visited in turn by consecutive resets."""
    physics = load_physics(xml_path, field)
    return _environment(ScoringTest(random=seed, field=field, time_limit=time_limit, **task_kwargs), physics)


@SUITE.add("training")
def training(seed: int | np.random.RandomState | None = None, *, time_limit: float = TIME_LIMIT,
             xml_path: str | Path | None = None, field: FieldParams | None = None, **task_kwargs: Any,
             ) -> control.Environment:
    """Random training situations over the field (paper §7)."""
    physics = load_physics(xml_path, field)
    return _environment(Training(random=seed, field=field, time_limit=time_limit, **task_kwargs), physics)


# -- tasks -------------------------------------------------------------------------------------------------------------
class SoccerTask(base.Task):
    """Common rules: the discrete macro-action loop, events, rewards and observations."""

    def __init__(self, random: int | np.random.RandomState | None = None, *, field: FieldParams | None = None,
                 variation: Variation | dict[str, Any] | None = None,
                 gait_params: gait.GaitParams | dict[str, Any] | None = None,
                 time_limit: float = TIME_LIMIT, perception: str = "ground_truth",
                 variation_draw: str = "uniform", start_pose: str = "given", odometry: Any = None) -> None:
        super().__init__(random=random)
        if perception not in PERCEPTION_MODES:
            raise ValueError(f"perception must be one of {PERCEPTION_MODES}, got {perception!r}")
        self.perception_mode = perception
        self.start_pose = start_pose
        self.ready_turns = 0  # the turns of this episode's ready phase (start_pose "unknown")
        self._measured = False  # the belief already holds the current frame (the ready phase's last one)
        self.camera = None  # tasks.perception.sim.CameraPerception, built with the physics
        self.world_model = None  # tasks.perception.world_model.WorldModel: camera mode, or noisy measurements
        self._last_action: int | None = None
        if not (finite_number(time_limit) and time_limit > 0):
            raise ValueError(f"time_limit must be a positive number of seconds, got {time_limit!r}")
        if time_limit > TIME_LIMIT_MAX:
            raise ValueError(f"time_limit must be at most {TIME_LIMIT_MAX:g} s (tasks.soccer.TIME_LIMIT_MAX: a longer "
                             f"episode could walk the robot out of the observation space's bounds), got {time_limit!r}")
        _check_field(field)
        if isinstance(gait_params, dict):  # plain data, as a run's config.json records it
            gait_params = gait.GaitParams.from_dict(gait_params, source="gait_params")
        if gait_params is not None and not isinstance(gait_params, gait.GaitParams):
            raise ValueError(f"gait_params must be a tasks.gait.GaitParams or a dict of its fields, got "
                             f"{type(gait_params).__name__}")
        self.time_limit = float(time_limit)
        self._field = field or FieldParams()
        self._variation = Variation.coerce(variation)
        check_start_pose(start_pose, perception, self._variation)
        self._odometry = _check_odometry(odometry, perception, self._variation)
        self._draw = check_draw(variation_draw)
        self._gait_params = gait_params or gait.GaitParams()
        self._runner: MacroRunner | None = None
        self._scaler: PhysicsScaler | None = None
        self.outcome: str | None = None
        self._event: str | None = None  # the event of the step just taken
        self._adopted: tuple[np.ndarray, np.ndarray] | None = None
        self.last_trajectory: dict[str, np.ndarray] = {}
        self.physics_scales: dict[str, float] = {}

    def reseed(self, seed: int) -> None:
        """Restart the task's draws from `seed` (a whole number in [0, 2**32 - 1]): what a seeded reset does, through
        gymnasium or a dm_env adapter alike, so the same seed gives the same situations."""
        self._random = np.random.RandomState(check_seed(seed))

    def close(self) -> None:
        """Release the head camera's renderer and GL context (the environment's close()); a later episode makes them
        again."""
        if self.camera is not None:
            self.camera.close()
            self.camera = None

    # -- dm_control hooks --------------------------------------------------------------------------------------------
    def action_spec(self, physics: SoccerPhysics) -> specs.DiscreteArray:
        return specs.DiscreteArray(NUM_ACTIONS, dtype=np.int64, name="action")

    def initialize_episode(self, physics: SoccerPhysics) -> None:
        if self._runner is None:
            self._runner = MacroRunner(physics)
            self._scaler = PhysicsScaler(physics.model.ptr)
            if has_world_model(self.perception_mode, self._variation):
                from tasks.perception.world_model import WorldModel

                self.world_model = WorldModel(self._field, odometry=self._odometry)
        if self.perception_mode == "camera" and self.camera is None:  # the first episode's, or one after close()
            from tasks.gl import prepare_gl_context
            from tasks.perception.sim import CameraPerception

            prepare_gl_context()  # the camera makes a GL context (tasks/gl.py says why this comes first)
            self.camera = CameraPerception(physics, field=self._field)
        if self.camera is not None:
            self.camera.reset()
        self._last_action = None
        self.physics_scales = self._scaler.apply(physics.model.ptr, physics.data.ptr, self._variation, self.random,
                                                  self._draw)
        self._adopted = None  # a batch's rollout left from an episode that ended in an error is not this one's
        robot, ball = self._situation()
        physics.place_robot(*robot)
        physics.place_ball(*ball)
        physics.forward()
        if self.world_model is not None:
            # Whoever sets up a situation puts the robot down at a known pose (the scoring test's start, a training
            # situation's), unless told otherwise; from then on only odometry and measurements move the belief. The
            # ball is not known.
            self.world_model.reset(robot_pose=robot if self.start_pose == "given" else None)
        self.outcome = None
        self._event = None
        self.ready_turns = 0
        if self.start_pose == "unknown":
            self._get_ready(physics)
        self.last_trajectory = {"time": np.array([physics.data.time]), "qpos": physics.data.qpos[None].copy()}
        super().initialize_episode(physics)

    def plan(self, action: Any, physics: SoccerPhysics) -> np.ndarray:
        """The control sequence (n_steps, nu) of `action` from now: the gait, with this action's timing jitter."""
        action = gait.check_action(action)
        self._last_action = action
        time_scale = draw_scale(self.random, self._variation.timing_jitter, self._draw)
        return gait.macro_ctrl(physics.model.ptr, action, params=self._gait_params, time_scale=time_scale)

    def adopt(self, ctrl: np.ndarray, states: np.ndarray) -> None:
        """Use a rollout made elsewhere (a batch of worlds, `tasks.batch`, which has checked it with `runner.check`) for
        the next step instead of running one."""
        self._adopted = (ctrl, states)

    def before_step(self, action: Any, physics: SoccerPhysics) -> None:
        # The Environment takes the last physics step itself (n_sub_steps=1), with the last control row.
        if self._adopted is not None:
            ctrl, states = self._adopted
            self._adopted = None
            self.last_trajectory = self._runner.finish(physics, states, ctrl[:-1], checked=True)
        else:
            ctrl = self.plan(action, physics)
            self.last_trajectory = self._runner.run(physics, ctrl[:-1])
        physics.data.ctrl[:] = ctrl[-1]

    @property
    def runner(self) -> MacroRunner:
        return self._runner

    def after_step(self, physics: SoccerPhysics) -> None:
        traj = self.last_trajectory
        qpos = np.concatenate([traj["qpos"], physics.data.qpos[None]])
        self.last_trajectory = {"time": np.append(traj["time"], physics.data.time), "qpos": qpos}
        self._event = self._first_event(physics, qpos)
        if self._event is not None:
            self.outcome = self._event

    def _get_ready(self, physics: SoccerPhysics) -> None:
        """The ready phase of a robot put down anywhere, as the robot environment's (`RobotEnv._get_ready`): it turns
        in place, `READY_TURN` at a time and at most a full circle (`WorldModel.ready_turns_max`), until the belief
        is `ready`; each turn is a whole macro action on the physics, its odometry and frame enter the belief. The turns
        are not part of the episode: the episode's clock (the physics time) starts at 0 after them, as the robot's
        elapsed time does. What they do to the ball is the first step's to find (a ball turned out counts there)."""
        from tasks.perception import world_model as world_model_lib

        self._update_belief(physics)
        while not self.world_model.ready and self.ready_turns < self.world_model.ready_turns_max:
            ctrl = self.plan(world_model_lib.READY_TURN, physics)  # the turn's odometry enters at the next update
            self._runner.run(physics, ctrl[:-1])
            physics.data.ctrl[:] = ctrl[-1]
            physics.step()  # the last control row, as the Environment's own step takes it
            self.ready_turns += 1
            self._update_belief(physics)
        physics.data.time = 0.0
        self._measured = True

    def get_observation(self, physics: SoccerPhysics) -> collections.OrderedDict:
        if self.world_model is None:
            return collections.OrderedDict(state=state_lib.compute_state(**physics.measurements()))
        if self._measured:  # the ready phase's last frame is in the belief already
            self._measured = False
        else:
            self._update_belief(physics)
        return collections.OrderedDict(state=self.world_model.state())

    def _update_belief(self, physics: SoccerPhysics) -> None:
        """The world model's step: the last executed action's odometry, then this state's measurements."""
        wm, action = self.world_model, self._last_action
        self._last_action = None  # each executed action enters the odometry once
        pos_sd, head_sd = self._variation.position_noise, self._variation.heading_noise
        if action is not None:
            wm.predict(action)
        if self.camera is not None:
            # One frame per macro action, taken standing after the pause; its posts are labelled with the belief.
            ego = self.camera.ego_measurements(physics, prior_pose=wm.prior_pose())
            seen = {}
            for name in ("ball", "left_post", "right_post", "own_left_post", "own_right_post"):
                point = getattr(ego, name)
                if point is not None:
                    xy = np.asarray(point.xy, dtype=np.float64)
                    if head_sd > 0:  # a camera yaw error turns everything it sees
                        xy = _rot(self.random.normal(0.0, head_sd)) @ xy
                    if pos_sd > 0:
                        xy = xy + self.random.normal(0.0, pos_sd, 2)
                    seen[f"{name}_ego"] = xy
            if ego.line_points is not None and len(ego.line_points):
                pts = ego.line_points  # one camera error for the whole frame's markings
                if head_sd > 0:
                    pts = pts @ _rot(self.random.normal(0.0, head_sd)).T
                if pos_sd > 0:
                    pts = pts + self.random.normal(0.0, pos_sd, 2)
                seen["line_points_ego"] = pts
            wm.update(**seen)
        else:
            # Noisy field-frame measurements of the robot and the ball, as an overhead tracker gives them.
            truth = physics.measurements()
            pose = np.append(truth["robot_xy"], truth["robot_heading"])
            pose = pose + np.append(self.random.normal(0.0, pos_sd, 2), self.random.normal(0.0, head_sd))
            ball = truth["ball_xy"] + self.random.normal(0.0, pos_sd, 2)
            sd = (max(pos_sd, 1e-3), max(pos_sd, 1e-3), max(head_sd, 1e-3))
            wm.update(robot_pose_field=pose, robot_pose_sd=sd, ball_field=ball, ball_field_sd=max(pos_sd, 1e-3))

    def get_reward(self, physics: SoccerPhysics) -> float:
        bonus = EVENT_REWARD.get(self._event, 0.0)
        return STEP_REWARD + bonus

    def get_termination(self, physics: SoccerPhysics) -> float | None:
        if self._event is not None:
            return 0.0
        if physics.data.time >= self.time_limit - 1e-6:
            self.outcome = "timeout"
            return 1.0
        return None

    # -- events ------------------------------------------------------------------------------------------------------
    def _first_event(self, physics: SoccerPhysics, qpos: np.ndarray) -> str | None:
        b = physics.qpos_index("ball_root")
        r = physics.qpos_index("root")
        ball_xy = qpos[:, b : b + 2]
        quat = qpos[:, r + 3 : r + 7]
        # z component of the trunk's up axis, from its quaternion (w, x, y, z).
        up_z = 1.0 - 2.0 * (quat[:, 1] ** 2 + quat[:, 2] ** 2) / np.sum(quat**2, axis=1)
        flags = {"success": rules.ball_in_goal(ball_xy, self._field), "failure": rules.ball_out(ball_xy, self._field),
                 "fall": up_z < math.cos(FALL_TILT)}
        first = {name: int(np.argmax(f)) for name, f in flags.items() if f.any()}
        return min(first, key=first.get) if first else None

    # -- situations --------------------------------------------------------------------------------------------------
    def _situation(self) -> tuple[tuple[float, float, float], tuple[float, float]]:
        raise NotImplementedError


class ScoringTest(SoccerTask):
    """Ten fixed ball positions; consecutive resets cycle through them. `select_position(k)` picks the next one."""

    def __init__(self, random: Any = None, *, position: int | None = None, **kwargs: Any) -> None:
        super().__init__(random=random, **kwargs)
        # Where the cycle starts, and restarts with a seeded gymnasium reset: the position the task was made with.
        self.first_position = 0 if position is None else self.checked_position(position)
        self._next = self.first_position
        self.position: int | None = None

    @staticmethod
    def checked_position(k: Any) -> int:
        """`k` as a scoring-test position, or ValueError."""
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 0 <= k < len(SCORING_BALL_ANGLES_DEG):
            raise ValueError(f"scoring_test position must be an int in [0, {len(SCORING_BALL_ANGLES_DEG)}), got {k!r}")
        return int(k)

    def select_position(self, k: int) -> None:
        self._next = self.checked_position(k)

    def reseed(self, seed: int) -> None:
        """As every task's, and the scoring cycle restarts at the position the task was made with."""
        super().reseed(seed)
        self.select_position(self.first_position)

    def _situation(self) -> tuple[tuple[float, float, float], tuple[float, float]]:
        self.position = self._next
        self._next = (self._next + 1) % len(SCORING_BALL_ANGLES_DEG)
        return scoring_situation(self._field, self.position)


class Training(SoccerTask):
    """Random situations: ball uniform over most of the field, robot near it at any bearing and heading."""

    def _situation(self) -> tuple[tuple[float, float, float], tuple[float, float]]:
        f, rng = self._field, self.random
        xmax, ymax = (half - TRAINING_ROBOT_BOX for half in f.carpet_half_size)
        bx, by = rng.uniform(*TRAINING_BALL_X), rng.uniform(*TRAINING_BALL_Y)
        for _ in range(10_000):  # rejection sampling keeps the robot on the carpet; most draws are inside
            dist, bearing = rng.uniform(*TRAINING_ROBOT_DIST), rng.uniform(-math.pi, math.pi)
            rx, ry = bx + dist * math.cos(bearing), by + dist * math.sin(bearing)
            if abs(rx) < xmax and abs(ry) < ymax:
                break
        else:  # only a field too small for the situations' ranges gets here
            raise ValueError(f"training situations need a robot {TRAINING_ROBOT_DIST} m from a ball in x "
                             f"{TRAINING_BALL_X}, y {TRAINING_BALL_Y} and on the carpet; this field "
                             f"(half-length {f.half_length} m, half-width {f.half_width} m, margin {f.margin} m) has "
                             "no room for that")
        heading = rng.uniform(-math.pi, math.pi)
        return (rx, ry, heading), (bx, by)


def check_seed(seed: Any, *, name: str = "seed", high: int = SEED_MAX, why: str = "") -> int:
    """`seed` as an int, or ValueError naming `name`: a whole number (not a bool) in [0, high], what the tasks' numpy
    RandomState takes. `why` explains a `high` below SEED_MAX."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed <= high:
        raise ValueError(f"{name} must be a whole number in [0, {high}]{why}, got {seed!r}")
    return int(seed)


TASK_CLASSES: dict[str, type[SoccerTask]] = {"scoring_test": ScoringTest, "training": Training}


def task_arguments(name: str) -> set[str]:
    """The keywords the factory `SUITE[name]` takes: its own, and through its **task_kwargs those of the task class's
    constructors (read from the signatures, so a new task option needs no list updated)."""
    def keywords(fn: Any) -> tuple[set[str], bool]:
        params = inspect.signature(fn).parameters.values()
        named = {p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
        return named - {"self", "random"}, any(p.kind is p.VAR_KEYWORD for p in params)

    names, more = keywords(SUITE[name])
    for cls in TASK_CLASSES[name].__mro__:
        if not more or cls is base.Task:
            break
        if "__init__" in vars(cls):
            own, more = keywords(cls.__init__)
            names |= own
    return names


def check_task_arguments(name: str, kwargs: dict[str, Any], *, where: str, accepted: set[str],
                         task_label: dict[str, str]) -> None:
    """ValueError, in one line, for a keyword in `kwargs` outside `accepted`, listing the accepted ones.
    `task_label` names each task as the caller knows it (a task name, a gymnasium id)."""
    unknown = sorted(set(kwargs) - accepted)
    if not unknown:
        return
    notes = [f"{key} is for {task_label[other]} only" for key in unknown for other in TASK_CLASSES
             if other != name and key in task_arguments(other)]
    listed = ", ".join(repr(k) for k in unknown)
    raise ValueError(f"{where}: unknown argument{'s' if len(unknown) > 1 else ''} {listed}"
                     f"{' (' + '; '.join(notes) + ')' if notes else ''}; it takes {', '.join(sorted(accepted))}")


def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])
