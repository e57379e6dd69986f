"""The robot's belief about the world: its own pose and the ball, fused from measurements and executed macro actions.

    wm = WorldModel(field)                         # FieldParams: where the posts are
    wm.reset(robot_pose=(-0.6, 0.0, 0.0))          # a known start (the scoring test), or reset() for "anywhere"
    wm.update(odometry=action, ball_ego=(0.4, 0.1), left_post_ego=..., right_post_ego=...)
    state = wm.state()                             # the 27 variables, via tasks.state.compute_state

Two extended Kalman filters, numpy only (no MuJoCo), so the simulation's head camera, a real camera
(`tasks.perception.real.CameraSource`) and an overhead tracker all feed the same code:

- **Pose** (x, y, heading in the field frame). Prediction: the executed primitive's calibrated mean displacement in the
  robot's frame, with its calibrated spread (scaled by `odometry_inflation`, and at least `odometry_floor`, since
  primitives near the ball vary more than the table's) as process noise: `odometry=`, the robot's own calibration
  (`tasks.hardware.calibrate.load_odometry`), by default `PRIMITIVE_ODOMETRY`, the model's table of
  models/robosapien/README.md. Correction:
  each labelled goal post seen egocentrically (the opponent goal's yellow ones and the own goal's blue ones) is a
  range-and-bearing fix on a known landmark; each ground point of the
  white field markings (`line_points_ego`, tasks/perception/lines.py) is a 1-D fix, its distance to the nearest
  marking of the map (a boundary line, the halfway line, the centre circle); an overhead tracker's field-frame pose
  is a direct fix (`robot_pose_field`), gated as the ball's fixes are (below): a fix outside the gate is refused, and
  a second refused one that agrees with it re-initialises the pose there. While the heading is unknown (its standard
  deviation above `prior_heading_sd`: a start "anywhere"), posts and lines are not linearised at the belief: a goal's
  two posts initialise the pose, with their fixes' spread carried through the geometry, where that places the robot
  within `start_position_sd`; a far goal seen obliquely does not, and its pairs of successive frames are fused
  (moved by the odometry, combined where they agree) until together they do. Nothing else but a direct fix moves the
  pose; line points wait, too, while the position is less certain than their matching gate (`line_gate`).
  Post and ball fixes outside a 99.9 % Mahalanobis
  gate are rejected (a line point, beyond 3 standard deviations of its own residual); after `kidnap_after` frames
  whose two posts of one goal are both rejected, with no fix of that goal accepted between them, and each pair
  agreeing with the one before, the pose is re-initialised from the last two posts (a kidnapped robot: picked up and
  put down elsewhere, or an odometry failure). Two pairs agree when the belief puts their posts at the same field
  points (a 99.9 % gate on the difference, with both pairs' covariances, the pose's included): odometry moves the
  belief as it moves the robot, so a kidnapped robot's real posts stay at one place in the belief's field frame, where
  false pairs fall at unrelated places; a pair that does not agree starts the count again.
- **Ball** (x, y in the field frame). Prediction: the ball stays where it is unless the robot walks into it: when a
  forward walk's swept corridor (the feet's width, from the toes to the toes' end position) contains the ball's
  estimate, the ball is pushed to just ahead of the toes' end position, with a large spread along the walk and a
  small one across it; an estimate inside the feet is moved out of them. Its uncertainty grows
  every action (`ball_process_sd`), so a ball out of view is predicted, not frozen; `ball_age` and the spread say how
  stale it is (the 27 state variables do not carry them: the start-up phase, `ready`, and the robot environment read
  them). Correction: the egocentric measurement, turned into the field frame with the pose belief (the pose's
  uncertainty is added to the measurement's), or a tracker's field-frame measurement. A fix outside the gate is
  refused and kept as the candidate: its field-frame position and covariance, moved by each action as the ball would
  be (the same drift, the same push). A later refused fix is believed only when it agrees with the candidate (a
  99.9 % gate on their difference, with the sum of their covariances): the ball moved unseen (kicked, or pushed by a
  walk the model missed), and the estimate's spread is widened to reach the fix. One that does not agree replaces the
  candidate and is refused too. So false detections at unrelated places (a post's blob, then a foot's) never move the
  ball, and a ball that really moved is believed at its second sighting, in the next frame or later. An accepted fix
  forgets the candidate (the ball was where it was believed), as does `reset()`; `rejections` counts every refused fix.

Lost targets: nothing is ever held: an unseen ball follows the motion model and its standard deviation grows; the posts
are map landmarks, so the state's post positions are the map's, seen through the pose belief.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tasks import state as state_lib
from tasks.actions import check_action
from tasks.field import OBSERVATION_REACH, FieldParams
from tasks.perception.lines import FieldLines
from tasks.perception.posts import pose_from_posts, post_positions

# The four primitives' displacement in the robot's frame at the action's start: (dx m, dy m, dyaw rad) mean and
# standard deviation, from the primitive table of models/robosapien/README.md (`python -m tasks.calibrate --n 100`,
# 2026-12-13). tests/test_world_model.py checks that these agree with the README's table.
PRIMITIVE_ODOMETRY: dict[int, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    0: ((0.126, -0.000, math.radians(-0.1)), (0.005, 0.002, math.radians(2.5))),
    1: ((-0.080, -0.000, math.radians(0.1)), (0.001, 0.001, math.radians(0.8))),
    2: ((-0.005, 0.001, math.radians(-32.3)), (0.001, 0.000, math.radians(0.4))),
    3: ((-0.003, -0.001, math.radians(32.5)), (0.001, 0.000, math.radians(0.4))),
}
Odometry = dict[int, tuple[tuple[float, float, float], tuple[float, float, float]]]  # PRIMITIVE_ODOMETRY's shape
WALK_FORWARD = 0
# The ready phase of a robot put down anywhere (tasks/soccer.py's `start_pose="unknown"`, the robot environment's
# `_get_ready`): it turns in place, READY_TURN at a time (turn_left), until the belief is `ready`, and at most a full
# circle of this robot's turn (`WorldModel.ready_turns_max`: 11 of the model's 32.5 degrees). Action indices are
# tasks.gait.ACTION_NAMES' (tests/test_world_model.py).
READY_TURN = 3
_SAME_PLACE_M = 1e-6  # two posts measured closer than this are one blob taken for both
_GATE_2D = 13.82  # chi-square, 2 degrees of freedom, 99.9 %
_GATE_3D = 16.27  # chi-square, 3 degrees of freedom, 99.9 %
_GATE_4D = 18.47  # chi-square, 4 degrees of freedom, 99.9 %


@dataclass(frozen=True)
class WorldModelParams:
    """Noise and geometry of the filters (m, rad). Defaults are assumptions, tuned on seeds 0-9 of the scoring test."""

    odometry_inflation: float = 1.0  # x the calibrated spread (1.5 and 3 did worse on the tuning seeds)
    # The least spread per action: the calibrated spreads come from the robot alone; near the ball, and on the real
    # robot, a primitive varies more (a turn that brushes the ball, a foot that slips).
    odometry_floor: tuple[float, float, float] = (0.01, 0.01, math.radians(3.0))
    post_sd: float = 0.03  # a post fix's standard deviation, plus ...
    post_sd_per_m: float = 0.03  # ... this much per metre of range
    ball_sd: float = 0.02  # a ball fix's standard deviation, plus ...
    ball_sd_per_m: float = 0.04  # ... this much per metre of range
    ball_process_sd: float = 0.01  # the ball's own drift per action (it rolls on after a push)
    push_sd: float = 0.06  # spread of where a pushed ball ends up, along the walk (how far it rolls) ...
    push_sd_across: float = 0.02  # ... and across it: a pushed ball keeps its place across the feet
    foot_half_width: float = 0.09  # the corridor a forward walk sweeps: the feet's outer edges (+ the ball's radius)
    toe_x: float = 0.07  # the toes' ego x in the standing pose (the feet reach 6 cm ahead of the ankles) ...
    heel_x: float = -0.05  # ... and the heels' (12 cm feet)
    push_ahead: float = 0.035  # a pushed ball's centre ends this far ahead of the toes' end position (its radius)
    body_half_width: float = 0.06  # a ball centre this close sideways and behind the toes' front would be in the feet
    # Field lines and the centre circle (tasks/perception/lines.py): each matched ground point is a 1-D fix, its
    # distance to the marking's centre line (a 5 cm line: 1.4 cm uniform across it, plus the projection's error).
    field_lines: bool = True
    line_sd: float = 0.02  # a line point's standard deviation, plus ...
    line_sd_per_m: float = 0.02  # ... this much per metre of range
    line_independent: float = 8.0  # the points of one frame share its attitude error: they count as this many
    line_gate: float = 0.25  # m: a point farther from every marking is not matched (nor beyond 3 sd of its residual)
    own_goal_posts: bool = True  # the own (blue) goal's posts as landmarks too
    kidnap_after: int = 2  # refused pairs of one goal in a row, each agreeing with the last, to re-initialise the pose
    prior_heading_sd: float = math.radians(30.0)  # a less certain heading labels no posts (`prior_pose`)
    # A start "anywhere" takes a goal's two posts only where they place the robot within this (m, the larger axis of
    # their spread carried through the geometry): from anywhere on the field one goal seen head-on does (0.04-0.28 m),
    # a far goal seen obliquely does not (0.67 m at 4 m, 20 deg off in the emulator's head camera), but the pairs of a
    # few frames fused do (`_fuse_start_fix`). An assumption.
    start_position_sd: float = 0.4
    initial_pose_sd: tuple[float, float, float] = (0.02, 0.02, math.radians(2.0))
    unknown_pose_sd: tuple[float, float, float] = (1.5, 1.0, math.pi)
    unknown_ball_sd: float = 1.5
    # The ready phase's most turns; None: the number that comes nearest a full circle of the odometry's READY_TURN
    # (0: no ready phase).
    ready_turns: int | None = None


def checked_odometry(table: Any) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """An odometry table as arrays: every action of PRIMITIVE_ODOMETRY with a finite mean and a spread >= 0. The
    actions may be given as their index or its string (a table as JSON holds it: `odometry_as_data`)."""
    keys = None
    if isinstance(table, dict):
        try:
            keys = sorted(int(k) for k in table if not isinstance(k, bool))
        except (TypeError, ValueError):
            keys = None
    if keys != sorted(PRIMITIVE_ODOMETRY) or len(table) != len(keys):
        got = sorted(map(str, table)) if isinstance(table, dict) else type(table).__name__
        raise ValueError(f"odometry: expected a table of the actions {sorted(PRIMITIVE_ODOMETRY)}, got {got}")
    out = {}
    for action, entry in table.items():
        try:
            mean, sd = (np.asarray(v, dtype=np.float64) for v in entry)
        except (TypeError, ValueError):
            mean = sd = np.empty(0)
        if mean.shape != (3,) or sd.shape != (3,) or not (np.all(np.isfinite(mean)) and np.all(np.isfinite(sd))) \
                or np.any(sd < 0):
            raise ValueError(f"odometry[{action}]: expected ((dx, dy, dyaw), (sd_dx, sd_dy, sd_dyaw)), finite, "
                             f"spreads >= 0 (m, rad), got {entry!r}")
        out[int(action)] = (mean, sd)
    return out


def odometry_as_data(table: Any) -> dict[str, list[list[float]]]:
    """An odometry table as plain JSON data ({"0": [[dx, dy, dyaw], [sd_dx, sd_dy, sd_dyaw]], ...}), as a run's
    config.json records it; `checked_odometry` reads it back."""
    return {str(a): [mean.tolist(), sd.tolist()] for a, (mean, sd) in sorted(checked_odometry(table).items())}


def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _pose_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a - b for poses (x, y, heading), the heading's difference wrapped."""
    d = a - b
    d[2] = _wrap(d[2])
    return d


def _d2(d: np.ndarray, s: np.ndarray) -> float:
    """The squared Mahalanobis distance of a difference `d` with covariance `s`."""
    return float(d @ np.linalg.solve(s, d))


def _compose(pose: np.ndarray, cov: np.ndarray, mean: np.ndarray, sd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A pose (x, y, heading) and its covariance after a displacement `mean` (robot frame) with spread `sd`."""
    x, y, th = pose
    r = _rot(th)
    dxy = r @ mean[:2]
    # Jacobians of the pose composition with respect to the pose and to the odometry (robot frame).
    f = np.eye(3)
    f[0, 2], f[1, 2] = -dxy[1], dxy[0]
    g = np.zeros((3, 3))
    g[:2, :2], g[2, 2] = r, 1.0
    return np.array([x + dxy[0], y + dxy[1], _wrap(th + mean[2])]), f @ cov @ f.T + g @ np.diag(sd**2) @ g.T


# What `update` (and `reset`) take: the shape of each measurement and spread (None: points, (n, 2)).
_SHAPES: dict[str, tuple[int, ...] | None] = {
    "ball_ego": (2,), "left_post_ego": (2,), "right_post_ego": (2,), "own_left_post_ego": (2,),
    "own_right_post_ego": (2,), "line_points_ego": None, "robot_pose_field": (3,), "ball_field": (2,),
    "robot_pose_sd": (3,), "ball_field_sd": (), "robot_pose": (3,), "ball_xy": (2,)}


def _checked(name: str, value: Any, *, spread: bool = False, where: str = "WorldModel.update") -> np.ndarray:
    """`value` as a float array of `_SHAPES[name]`, finite, within +-OBSERVATION_REACH (and >= 0 for a `spread`),
    or ValueError naming `name`. No field reaches farther (tasks.field): a value beyond is a source's fault, and its
    squares would overflow the filter."""
    shape = _SHAPES[name]
    try:
        z = np.array(value, dtype=np.float64)  # a copy: the filter keeps some (a start, a refused fix) past the call
    except (TypeError, ValueError):
        z = np.full(1, np.nan)
    ok = z.shape == shape if shape is not None else z.size == 0 or (z.ndim == 2 and z.shape[1] == 2)
    # One comparison finds NaN, inf and values beyond the reach alike (a NaN compares False): it runs for every
    # measurement of every filter step.
    if not ok or not (np.abs(z) <= OBSERVATION_REACH).all() or (spread and (z < 0).any()):
        what = "finite (x, y) points, (n, 2)" if shape is None else (
            f"{shape[0]} finite numbers" if shape else "a finite number")
        seen = "" if where != "WorldModel.update" else " (None: not seen)"
        raise ValueError(f"{where}: {name} must be {what}{' >= 0' if spread else ''} within +-{OBSERVATION_REACH:g}"
                         f"{seen}, got {value!r}")
    return z


def _capped(cov: np.ndarray, sd_max: np.ndarray) -> np.ndarray:
    """`cov` with each standard deviation at most `sd_max`, the correlations kept (D cov D, D diagonal <= 1, stays
    positive semi-definite): beyond the carpet's size, or a full turn of heading, a spread says nothing more. No
    episode comes near either (a start "anywhere" is 1.5 m and half a turn)."""
    sd = np.sqrt(np.diag(cov))
    d = np.minimum(1.0, sd_max / np.maximum(sd, 1e-300))
    return cov * np.outer(d, d) if np.any(d < 1.0) else cov


def _largest_sd(cov: np.ndarray) -> float:
    """The position's standard deviation along its larger principal axis (m), from a pose covariance."""
    return float(math.sqrt(max(np.linalg.eigvalsh(cov[:2, :2]))))


class WorldModel:
    """Belief over the robot's pose and the ball's position (see the module docstring)."""

    def __init__(self, field: FieldParams | None = None, params: WorldModelParams | None = None,
                 odometry: Odometry | None = None) -> None:
        self.field = field or FieldParams()
        self.params = params or WorldModelParams()
        # The motion model: the primitives as this robot walks them (a real robot's calibration,
        # `tasks.hardware.calibrate.load_odometry`), by default the model's own table.
        self.odometry = checked_odometry(PRIMITIVE_ODOMETRY if odometry is None else odometry)
        self.posts = post_positions(self.field)  # (left, right) on the goal line, as the state takes them
        self.own_posts = post_positions(self.field, "own_goal")  # the own goal's, as an attacker facing it sees them
        self.lines = FieldLines(self.field)  # the markings' map
        carpet = 2 * max(self.field.carpet_half_size)  # the carpet's longer side
        self._pose_sd_max, self._ball_sd_max = np.array([carpet, carpet, 2 * math.pi]), np.array([carpet, carpet])
        self.reset()

    # -- lifecycle ---------------------------------------------------------------------------------------------------
    def reset(self, robot_pose: tuple[float, float, float] | None = None, ball_xy: tuple[float, float] | None = None,
              ) -> None:
        """Start an episode: from a known pose (and ball), or knowing nothing (pose and ball anywhere)."""
        p = self.params
        # Checked as update's measurements are: a NaN start would poison the belief for the whole episode.
        pose = None if robot_pose is None else _checked("robot_pose", robot_pose, where="WorldModel.reset")
        ball = None if ball_xy is None else _checked("ball_xy", ball_xy, where="WorldModel.reset")
        if pose is None:
            self.pose = np.zeros(3)
            self.pose_cov = np.diag(np.square(p.unknown_pose_sd))
        else:
            # wrapped only where needed: (a + pi) % 2pi - pi moves a heading already in range by a rounding error
            self.pose = pose if -math.pi <= pose[2] <= math.pi else np.array([pose[0], pose[1], _wrap(pose[2])])
            self.pose_cov = np.diag(np.square(p.initial_pose_sd))
        if ball_xy is None:
            self.ball = np.zeros(2)  # the centre spot
            self.ball_cov = np.eye(2) * p.unknown_ball_sd**2
        else:
            self.ball = ball
            self.ball_cov = np.eye(2) * p.ball_sd**2
        self.ball_age = 0 if ball_xy is not None else math.inf  # actions since the ball was last measured
        self.pose_age = 0 if robot_pose is not None else math.inf
        self._rejected_pairs = {"opponent_goal": 0, "own_goal": 0}  # per goal: refused pairs in a row that agree
        # Per goal, the last refused pair: where the belief put its two posts in the field (4,) and their covariance.
        self._refused_pair: dict[str, tuple[np.ndarray, np.ndarray] | None] = {"opponent_goal": None, "own_goal": None}
        # The last refused ball fix (field-frame position and covariance), until a fix is accepted: the candidate
        # that a later refused fix must agree with for the ball to be believed moved.
        self._ball_candidate: tuple[np.ndarray, np.ndarray] | None = None
        # The last refused direct pose fix (an overhead tracker's), until one is accepted, moved by each action as the
        # robot would be: the pose a later refused fix must agree with for the robot to be believed moved.
        self._pose_candidate: tuple[np.ndarray, np.ndarray] | None = None
        # While the heading is unknown: the pose that the far pairs seen so far give together (pose, covariance), each
        # too uncertain alone to start from (`_fuse_start_fix`); moved by each action as the belief is.
        self._start_fix: tuple[np.ndarray, np.ndarray] | None = None
        self.rejections = 0  # measurements the gates refused, in this episode
        self.kidnaps = 0  # re-initialisations from the posts or from a tracker's fixes, in this episode

    # -- the one entry point -------------------------------------------------------------------------------------------
    def update(self, *, odometry: int | None = None, ball_ego: Any = None, left_post_ego: Any = None,
               right_post_ego: Any = None, own_left_post_ego: Any = None, own_right_post_ego: Any = None,
               line_points_ego: Any = None, robot_pose_field: Any = None, ball_field: Any = None,
               robot_pose_sd: tuple[float, float, float] = (0.02, 0.02, math.radians(2.0)),
               ball_field_sd: float = 0.02) -> None:
        """One filter step: the macro action executed since the last step (`odometry`, an action index, or None),
        then whatever was measured now. Egocentric measurements (x ahead, y left, m) come from a camera; field-frame
        ones (`robot_pose_field` = (x, y, heading), `ball_field` = (x, y)) from an overhead tracker. None = not seen.
        """
        given = {"ball_ego": ball_ego, "left_post_ego": left_post_ego, "right_post_ego": right_post_ego,
                 "own_left_post_ego": own_left_post_ego, "own_right_post_ego": own_right_post_ego,
                 "line_points_ego": line_points_ego, "robot_pose_field": robot_pose_field, "ball_field": ball_field}
        # Checked before the filter moves: one NaN would poison it for good.
        z = {name: _checked(name, value) for name, value in given.items() if value is not None}
        pose_sd = _checked("robot_pose_sd", robot_pose_sd, spread=True)
        ball_sd = float(_checked("ball_field_sd", ball_field_sd, spread=True))
        if odometry is not None:
            self.predict(odometry)
        if "robot_pose_field" in z:
            self._update_pose_direct(z["robot_pose_field"], pose_sd)
        goals = [("opponent_goal", ("left_post_ego", "right_post_ego"), self.posts)]
        if self.params.own_goal_posts:
            goals.append(("own_goal", ("own_left_post_ego", "own_right_post_ego"), self.own_posts))
        for goal, names, landmarks in goals:
            posts = [(z[n], m) for n, m in zip(names, landmarks, strict=True) if n in z]
            if len(posts) == 2 and np.hypot(*(posts[0][0] - posts[1][0])) < _SAME_PLACE_M:
                # One blob labelled as both posts (the posts stand a goal's width apart): neither is a fix, and the
                # pair would fix no heading.
                self.rejections += 1
                continue
            if posts:
                self._update_posts(posts, goal)
        if "line_points_ego" in z and self.params.field_lines and len(z["line_points_ego"]):
            self._update_lines(z["line_points_ego"])
        if "ball_field" in z:
            self._update_ball(z["ball_field"], np.eye(2) * ball_sd**2)
        elif "ball_ego" in z:
            self._update_ball_ego(z["ball_ego"])

    def update_from(self, measurement: Any, odometry: int | None = None) -> None:
        """One step from a robot environment's `tasks.hardware.perception.Measurement` (any `PerceptionSource`: the
        head camera's `CameraSource`, an overhead tracker, the emulator), or anything with its field names."""
        def get(name: str) -> Any:
            return getattr(measurement, name, None)

        self.update(odometry=odometry, ball_ego=get("ball_ego"), left_post_ego=get("left_post_ego"),
                    right_post_ego=get("right_post_ego"), own_left_post_ego=get("own_left_post_ego"),
                    own_right_post_ego=get("own_right_post_ego"), line_points_ego=get("line_points_ego"),
                    robot_pose_field=get("robot_pose"), ball_field=get("ball_xy"))

    # -- prediction ------------------------------------------------------------------------------------------------
    def predict(self, action: int) -> None:
        """The motion model of one executed macro action: the robot's odometry and the ball it may push."""
        action = check_action(action, name="odometry")  # the envs' rule: checked_odometry holds every action
        p = self.params
        mean, sd = self.odometry[action]
        sd = np.maximum(sd * p.odometry_inflation, p.odometry_floor)
        r = _rot(self.pose[2])
        old_xy = self.pose[:2].copy()
        self.pose, self.pose_cov = _compose(self.pose, self.pose_cov, mean, sd)
        self.pose_cov = _capped(self.pose_cov, self._pose_sd_max)
        self.pose_age += 1
        if self._start_fix is not None:
            self._start_fix = _compose(*self._start_fix, mean, sd)
        if self._pose_candidate is not None:
            self._pose_candidate = _compose(*self._pose_candidate, mean, sd)
        step = float(mean[0])
        self.ball, self.ball_cov = self._predict_ball(self.ball, self.ball_cov, action, r.T @ (self.ball - old_xy), step)
        self.ball_cov = _capped(self.ball_cov, self._ball_sd_max)
        self.ball_age += 1
        if self._ball_candidate is not None:  # a refused fix is a ball position too: it moves as the ball would
            z, cov = self._ball_candidate
            self._ball_candidate = self._predict_ball(z, cov, action, r.T @ (z - old_xy), step)
        if action == WALK_FORWARD:
            self._keep_ball_out_of_the_feet()

    def _predict_ball(self, ball: np.ndarray, cov: np.ndarray, action: int, ball_ego: np.ndarray, step: float,
                      ) -> tuple[np.ndarray, np.ndarray]:
        """A ball at `ball` (field frame; `ball_ego` in the robot's frame before the action) after the action."""
        p = self.params
        cov = cov + np.eye(2) * p.ball_process_sd**2
        if action != WALK_FORWARD:
            return ball, cov
        # The feet sweep from the toes to the toes' end position; a ball in that corridor is pushed ahead of them.
        end = p.toe_x + step
        if p.toe_x - 0.02 < ball_ego[0] < end + p.push_ahead and abs(ball_ego[1]) < p.foot_half_width:
            # Just ahead of the toes where the walk ends: in the new pose's frame, at the toes plus push_ahead.
            ahead = np.array([p.toe_x + p.push_ahead, ball_ego[1]])
            r = _rot(self.pose[2])
            ball = self.pose[:2] + r @ ahead
            cov = cov + r @ np.diag([p.push_sd**2, p.push_sd_across**2]) @ r.T
        return ball, cov

    # -- corrections -----------------------------------------------------------------------------------------------
    def _update_pose_direct(self, z: np.ndarray, sd: np.ndarray) -> None:
        """A field-frame pose fix (an overhead tracker's), gated as the ball's are: one outside the 99.9 % gate is
        refused and kept as the candidate (a marker misread); a later refused fix that agrees with it (a 99.9 % gate
        on their difference, the candidate moved by the actions since) re-initialises the pose at the fix: the robot
        was picked up and put down, or the belief was lost. Fused, a refused fix had put the belief halfway between
        two poses, neither supported, with a spread that claimed it was known."""
        r = np.diag(sd**2)
        nu = _pose_difference(z, self.pose)
        s = self.pose_cov + r
        if _d2(nu, s) > _GATE_3D:
            before, self._pose_candidate = self._pose_candidate, (z, r)
            if before is None or _d2(_pose_difference(z, before[0]), before[1] + r) > _GATE_3D:
                self.rejections += 1
                return
            self.pose, self.pose_cov = np.array([z[0], z[1], _wrap(z[2])]), r.copy()
            self._pose_candidate, self._start_fix = None, None
            self.kidnaps += 1
            self.pose_age = 0
            return
        self._pose_candidate = None
        self._kalman_pose(nu, np.eye(3), s)

    def _post_model(self, landmark: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predicted ego position of a map point and its Jacobian with respect to the pose."""
        x, y, th = self.pose
        c, s = math.cos(th), math.sin(th)
        d = landmark - self.pose[:2]
        z = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        h = np.array([[-c, -s, z[1]], [s, -c, -z[0]]])
        return z, h

    def _heading_known(self) -> bool:
        # The pose fixes below are linearised at the belief: from an unknown heading (a start "anywhere") they would
        # pull it onto whichever pose fits the linearisation, with a confidence it does not have. Within an episode
        # from a known start the heading stays known: 2 deg, plus at most 3 deg per action, stays under 30 deg for
        # the 83 actions of 300 s.
        return bool(self.pose_sd[2] <= self.params.prior_heading_sd)

    def _update_posts(self, posts: list[tuple[np.ndarray, np.ndarray]], goal: str = "opponent_goal") -> None:
        p = self.params
        if not self._heading_known():
            if len(posts) == 2:  # a goal's two posts give the whole pose, with no prior needed ...
                cov = self._pose_from_posts_cov(posts[0][0], posts[1][0], goal)
                # ... where they place it within start_position_sd: a far goal seen obliquely does not, and a pose
                # started from it labels the next posts wrongly (they are labelled by the belief) and locks on wrong.
                if _largest_sd(cov) <= p.start_position_sd:
                    self._relocalise(posts[0][0], posts[1][0], goal, kidnap=False)
                else:
                    self._fuse_start_fix(np.array(pose_from_posts(posts[0][0], posts[1][0], self.field, goal)), cov)
            return
        zs, hs, rs = [], [], []
        for z, landmark in posts:
            pred, h = self._post_model(landmark)
            sd = p.post_sd + p.post_sd_per_m * float(np.hypot(*z))
            zs.append(z - pred)
            hs.append(h)
            rs.append(np.eye(2) * sd**2)
        nu, h = np.concatenate(zs), np.vstack(hs)
        r = np.zeros((len(nu), len(nu)))
        for i, ri in enumerate(rs):
            r[2 * i:2 * i + 2, 2 * i:2 * i + 2] = ri
        s = h @ self.pose_cov @ h.T + r
        d2 = float(nu @ np.linalg.solve(s, nu))
        if d2 <= (_GATE_2D if len(posts) == 1 else _GATE_4D):
            self._kalman_pose(nu, h, s)
            self._rejected_pairs[goal], self._refused_pair[goal] = 0, None
            return
        self.rejections += 1
        if len(posts) == 2:
            # Where the belief puts the two posts in the field. A kidnapped robot's real posts stay at one place there
            # (odometry moves belief and robot alike, so the belief's error is a fixed transform); false pairs do not.
            fixes = [self._to_field(z) for z, _ in posts]
            seen = np.concatenate([w for w, _ in fixes])
            j = np.vstack([jw for _, jw in fixes])
            cov = j @ self.pose_cov @ j.T + r
            before = self._refused_pair[goal]
            agree = before is not None and _d2(seen - before[0], cov + before[1]) <= _GATE_4D
            self._rejected_pairs[goal] = self._rejected_pairs[goal] + 1 if agree else 1
            self._refused_pair[goal] = (seen, cov)
            if self._rejected_pairs[goal] >= p.kidnap_after:
                self._relocalise(posts[0][0], posts[1][0], goal)

    def _update_lines(self, pts: np.ndarray) -> None:
        """Point-to-line and point-to-circle fixes from the white markings' ground points (lines.py)."""
        p = self.params
        # A point's nearest marking means nothing without a pose: not with the heading unknown, nor with the position
        # less certain than the matching gate (a pair of far posts places the robot within decimetres only).
        if not self.localised:
            return
        resid, h, idx = self.lines.residuals(self.pose, pts, p.line_gate)
        if len(resid) == 0:
            return
        rng = np.hypot(pts[idx, 0], pts[idx, 1])
        sd = (p.line_sd + p.line_sd_per_m * rng) * math.sqrt(max(len(resid) / p.line_independent, 1.0))
        pred_var = np.einsum("ni,ij,nj->n", h, self.pose_cov, h) + sd**2
        ok = np.abs(resid) <= 3.0 * np.sqrt(pred_var)
        if not np.any(ok):
            self.rejections += 1
            return
        h, nu, r = h[ok], -resid[ok], sd[ok] ** 2
        s = h @ self.pose_cov @ h.T + np.diag(r)
        self._kalman_pose(nu, h, s)

    def _relocalise(self, left_ego: np.ndarray, right_ego: np.ndarray, goal: str, kidnap: bool = True) -> None:
        self.pose = np.array(pose_from_posts(left_ego, right_ego, self.field, goal))
        self.pose_cov = self._pose_from_posts_cov(left_ego, right_ego, goal)
        self._rejected_pairs[goal], self._refused_pair[goal] = 0, None
        self._start_fix = None
        self.kidnaps += kidnap
        self.pose_age = 0

    def _fuse_start_fix(self, pose: np.ndarray, cov: np.ndarray) -> None:
        """A pair too uncertain to start from alone (a far goal seen obliquely), fused with the ones before it.

        A turn apart, the far posts fall on other pixels, so the pairs' pose fixes are taken as independent (a range
        error common to the frames is not: it stays in the fused pose, tasks/perception/README.md): a fix that agrees
        with the fused one (a 99.9 % gate on their difference, with both covariances; the fused one moved by the
        actions since) refines it, one that does not replaces it. Once the fused pose places the robot within
        `start_position_sd`, it starts the belief, as one nearer pair would."""
        if self._start_fix is not None:
            fused, fused_cov = self._start_fix
            nu = _pose_difference(pose, fused)
            s = fused_cov + cov
            if _d2(nu, s) <= _GATE_3D:
                k = fused_cov @ np.linalg.inv(s)
                pose = fused + k @ nu
                pose[2] = _wrap(pose[2])
                cov = (np.eye(3) - k) @ fused_cov
        self._start_fix = (pose, cov)
        if _largest_sd(cov) <= self.params.start_position_sd:
            self.pose, self.pose_cov = pose.copy(), cov.copy()
            self._start_fix = None
            self.pose_age = 0

    def _pose_from_posts_cov(self, left_ego: np.ndarray, right_ego: np.ndarray, goal: str) -> np.ndarray:
        """The covariance of `pose_from_posts`: each post's fix error (post_sd plus post_sd_per_m of its range) carried
        through the pose's Jacobian. A far goal seen obliquely is a short baseline: a few centimetres on its posts
        turn the heading by degrees and move the robot by a lever of metres, which a spread from the range alone hid
        (a far pair's pose then won over every later, correct fix)."""
        p = self.params
        z = np.concatenate([left_ego, right_ego]).astype(np.float64)
        jac = np.zeros((3, 4))
        eps = 1e-4
        for i in range(4):
            dz = np.zeros(4)
            dz[i] = eps
            hi = np.array(pose_from_posts((z + dz)[:2], (z + dz)[2:], self.field, goal))
            lo = np.array(pose_from_posts((z - dz)[:2], (z - dz)[2:], self.field, goal))
            d = hi - lo
            d[2] = _wrap(d[2])
            jac[:, i] = d / (2 * eps)
        sd = [p.post_sd + p.post_sd_per_m * float(np.hypot(*z[k:k + 2])) for k in (0, 0, 2, 2)]
        return jac @ np.diag(np.square(sd)) @ jac.T

    def _kalman_pose(self, nu: np.ndarray, h: np.ndarray, s: np.ndarray) -> None:
        k = self.pose_cov @ h.T @ np.linalg.inv(s)
        self.pose = self.pose + k @ nu
        self.pose[2] = _wrap(self.pose[2])
        i_kh = np.eye(3) - k @ h
        self.pose_cov = i_kh @ self.pose_cov @ i_kh.T + k @ (s - h @ self.pose_cov @ h.T) @ k.T  # Joseph form
        self.pose_age = 0

    def _to_field(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """An egocentric point in the field frame, through the pose belief, and its Jacobian with respect to the pose:
        the pose's uncertainty moves the point's field position too, d(world)/d(pose) = [I, dR/dth z]."""
        r = _rot(self.pose[2])
        return self.pose[:2] + r @ z, np.hstack([np.eye(2), (np.array([[0.0, -1.0], [1.0, 0.0]]) @ r @ z)[:, None]])

    def _update_ball_ego(self, z: np.ndarray) -> None:
        p = self.params
        r = _rot(self.pose[2])
        world, j = self._to_field(z)
        sd = p.ball_sd + p.ball_sd_per_m * float(np.hypot(*z))
        cov = r @ (np.eye(2) * sd**2) @ r.T + j @ self.pose_cov @ j.T
        self._update_ball(world, cov)

    def _update_ball(self, z: np.ndarray, r: np.ndarray) -> None:
        nu = z - self.ball
        s = self.ball_cov + r
        if float(nu @ np.linalg.solve(s, nu)) > _GATE_2D:
            if not self._agrees_with_candidate(z, r):
                # An implausible jump is taken for a false detection (a post's or a foot's blob), and remembered:
                # false detections fall at unrelated places, a ball that moved unseen is seen where it lies.
                self._ball_candidate = (z.copy(), r.copy())
                self.rejections += 1
                return
            # Two refused fixes at one place: the ball moved unseen (kicked, or pushed by a walk the model missed);
            # the estimate's spread is widened to reach the fix, which is believed.
            self.ball_cov = self.ball_cov + np.outer(nu, nu)
            s = self.ball_cov + r
        self._ball_candidate = None
        k = self.ball_cov @ np.linalg.inv(s)
        self.ball = self.ball + k @ nu
        self.ball_cov = (np.eye(2) - k) @ self.ball_cov
        self.ball_age = 0
        self._keep_ball_out_of_the_feet()

    def _agrees_with_candidate(self, z: np.ndarray, r: np.ndarray) -> bool:
        """Whether a refused fix lies where the remembered refused one (moved by the actions since) does: a 99.9 %
        gate on their difference, with both fixes' covariances."""
        if self._ball_candidate is None:
            return False
        c, c_cov = self._ball_candidate
        return _d2(z - c, c_cov + r) <= _GATE_2D

    def _keep_ball_out_of_the_feet(self) -> None:
        """The ball cannot overlap the robot: an estimate inside the feet is moved to the toes' front (a state
        constraint; noisy fixes of a ball being dribbled would otherwise put it under the robot)."""
        p = self.params
        ego = self.ball_ego()
        front, back = p.toe_x + self.field.ball_radius, p.heel_x - self.field.ball_radius
        if back < ego[0] < front and abs(ego[1]) < p.body_half_width:
            # Out at the nearer end: ahead of the toes or behind the heels.
            x = front if ego[0] >= 0.5 * (p.toe_x + p.heel_x) else back
            self.ball = self.pose[:2] + _rot(self.pose[2]) @ np.array([x, ego[1]])

    # -- what the state is computed from ------------------------------------------------------------------------------
    def measurements(self) -> dict[str, np.ndarray]:
        """The keys of `SoccerPhysics.measurements()`, from the belief."""
        return {"robot_xy": self.pose[:2].copy(), "robot_heading": np.float64(self.pose[2]),
                "ball_xy": self.ball.copy(), "left_post_xy": self.posts[0].copy(),
                "right_post_xy": self.posts[1].copy()}

    def state(self) -> np.ndarray:
        return state_lib.compute_state(**self.measurements())

    def prior_pose(self) -> np.ndarray:
        """The pose that labels a camera's posts (x, y, heading): the belief, with a NaN heading while the heading is
        unknown (its standard deviation above `prior_heading_sd`), so that posts are labelled without a prior."""
        prior = self.pose.copy()
        if self.pose_sd[2] > self.params.prior_heading_sd:
            prior[2] = np.nan
        return prior

    def ball_ego(self) -> np.ndarray:
        return _rot(self.pose[2]).T @ (self.ball - self.pose[:2])

    @property
    def pose_sd(self) -> np.ndarray:
        return np.sqrt(np.diag(self.pose_cov))

    @property
    def position_sd(self) -> float:
        """The position estimate's standard deviation (m, the larger principal axis)."""
        return _largest_sd(self.pose_cov)

    @property
    def localised(self) -> bool:
        """Whether the belief places the robot well enough to match line points to markings: the heading known (within
        `prior_heading_sd`) and the position within `line_gate`."""
        return self._heading_known() and self.position_sd <= self.params.line_gate

    @property
    def ready_turns_max(self) -> int:
        """The most turns of a ready phase: `params.ready_turns`, by default those nearest a full circle of this
        robot's READY_TURN (11 of the model's table's 32.5 degrees; 14 of a robot that turns 25)."""
        if self.params.ready_turns is not None:
            return self.params.ready_turns
        return max(1, round(2 * math.pi / max(abs(float(self.odometry[READY_TURN][0][2])), 1e-3)))

    @property
    def ready(self) -> bool:
        """Whether there is something to act on: the belief `localised` and the ball measured at least once."""
        return self.localised and math.isfinite(self.ball_age)

    @property
    def ball_sd(self) -> float:
        """The ball estimate's standard deviation (m, the larger principal axis)."""
        return float(math.sqrt(max(np.linalg.eigvalsh(self.ball_cov))))
