"""From image detections to egocentric measurements: the ball and the left and right posts on the ground, in metres.

Ball: the ray through the blob's centre meets the plane z = ball radius at the ball's centre. The apparent radius gives
a second range; their disagreement lowers the confidence (an orange thing that is not the ball, a half-hidden ball).

Posts: the ray through the lowest post pixels meets the carpet at the near edge of the post's base; the axis lies one
post radius further along the ray. The state's post positions are the goal-line points in front of the axes
(tasks/physics.py `post_positions`), so where the goal's orientation is known (a prior heading), the axis is moved back
to the goal line; otherwise the near edge itself is reported (at most one post radius off).

Both goals' posts go through the same steps, each goal with its own prediction and goal-line normal (the own, blue,
goal's posts are told from the opponent's, yellow, ones by their colour).

Labels: with a predicted pair of ego post positions (from a pose estimate and the field map), the detected posts are
matched to the prediction by bearing. Without one, two posts are labelled as seen from the field side of the goal line
(the left post has the larger bearing) and a single post cannot be labelled, so it is dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tasks.field import GOALS, FieldParams, goal_posts
from tasks.perception.camera import CameraModel
from tasks.perception.detect import Detections, PostBlob, check_frame_size


@dataclass(frozen=True)
class Limits:
    """How far the camera is trusted (m), like a real camera's usable range."""

    ball_max_dist: float = 4.5
    post_max_dist: float = 6.0
    min_confidence: float = 0.2
    label_gate_deg: float = 12.0  # a post more than this off its predicted bearing is not labelled
    post_merge_dist: float = 0.3  # m: post candidates nearer each other than this are pieces of one post

    def __post_init__(self) -> None:
        for name in ("ball_max_dist", "post_max_dist"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"Limits.{name} must be a positive number of metres, got {v!r}")
        for name in ("label_gate_deg", "post_merge_dist"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"Limits.{name} must be a number >= 0, got {v!r}")
        if not 0 <= self.min_confidence <= 1:
            raise ValueError(f"Limits.min_confidence must be in [0, 1], got {self.min_confidence!r}")


@dataclass(frozen=True)
class EgoPoint:
    xy: tuple[float, float]  # ego (x ahead, y left), m
    confidence: float
    pixel: tuple[float, float]

    @property
    def angle(self) -> float:
        return math.atan2(self.xy[1], self.xy[0])

    @property
    def dist(self) -> float:
        return math.hypot(*self.xy)


@dataclass(frozen=True)
class EgoMeasurement:
    """Egocentric measurements of one frame; None = not seen (or seen but not usable)."""

    ball: EgoPoint | None
    left_post: EgoPoint | None
    right_post: EgoPoint | None
    unlabelled_posts: int = 0  # posts seen that could not be told left or right
    line_points: np.ndarray | None = None  # (n, 2) ground points of the white field markings (lines.py)
    # The own (blue) goal's posts, left and right as an attacker facing that goal sees them (tasks/field.py).
    own_left_post: EgoPoint | None = None
    own_right_post: EgoPoint | None = None


def ball_ego(det: Detections, cam: CameraModel, ball_radius: float, limits: Limits = Limits(),
             **attitude: float) -> EgoPoint | None:
    b = det.ball
    if b is None:
        return None
    xy = cam.ground_points(np.array([b.u, b.v]), plane_z=ball_radius, **attitude)
    if not np.all(np.isfinite(xy)):
        return None
    dist = float(np.hypot(*xy))
    if dist > limits.ball_max_dist:
        return None
    # Range from the apparent size: the sphere's angular radius is asin(r / range).
    _, t_cam = cam.pose_ego(**attitude)
    centre = np.array([xy[0], xy[1], ball_radius])
    rng = float(np.linalg.norm(centre - t_cam))
    f = 0.5 * (cam.intrinsics.fx + cam.intrinsics.fy)
    ang = math.atan(b.radius / f)
    rng_size = ball_radius / math.sin(ang) if ang > 0 else math.inf
    agreement = math.exp(-abs(math.log(rng / rng_size)) / 0.4) if rng_size > 0 else 0.0
    conf = b.confidence * (0.4 + 0.6 * agreement)
    if conf < limits.min_confidence:
        return None
    return EgoPoint((float(xy[0]), float(xy[1])), float(conf), (b.u, b.v))


_TALL_ENOUGH = 0.5  # a post blob with its top in view stands at least this share of a post's height
_SAME_BEARING = math.radians(1.5)  # the two posts are this close in bearing only in line, where one hides the other


def _post_points(blobs: tuple[PostBlob, ...], cam: CameraModel, post_radius: float, limits: Limits,
                 goal_normal: np.ndarray | None, post_height: float | None = None,
                 **attitude: float) -> list[EgoPoint]:
    found: list[tuple[float, np.ndarray, EgoPoint]] = []
    for p in blobs:
        if not p.foot_visible:
            continue
        near = cam.ground_points(np.array([p.u, p.v_bottom]), plane_z=0.0, **attitude)
        if not np.all(np.isfinite(near)):
            continue
        d = float(np.hypot(*near))
        if d > limits.post_max_dist or d < 1e-6:
            continue
        axis = near + post_radius * near / d
        # A post is post_height tall and nothing in play hides its top: a blob of the goal's colour whose top is in
        # view and less than half that high is something else. The orange ball's shaded rim reads as yellow (its
        # darker limb shifts to hue 22-39), and such a sliver so near would start a localisation from a false pair.
        if post_height is not None and p.top_height < _TALL_ENOUGH * post_height:
            continue
        # goal_normal: unit ego vector from the goal line into the field; the state's post point is on the goal line.
        xy = axis + post_radius * goal_normal if goal_normal is not None else near
        if p.confidence >= limits.min_confidence:
            found.append((p.width * p.confidence, axis, EgoPoint((float(xy[0]), float(xy[1])), p.confidence,
                                                                  (p.u, p.v_bottom))))
    # Pieces of one post (split where the image border or an occluder cuts it): keep the widest, most confident.
    found.sort(key=lambda f: -f[0])
    out: list[EgoPoint] = []
    kept: list[np.ndarray] = []
    for _, axis, point in found:
        # One post at two ranges along the same bearing: a sliver beside the post (a wide lens's edge stretches it)
        # whose foot looks higher, so farther.
        if all(np.hypot(*(axis - k)) >= limits.post_merge_dist
               and _bearing_gap(math.atan2(axis[1], axis[0]), math.atan2(k[1], k[0])) >= _SAME_BEARING for k in kept):
            kept.append(axis)
            out.append(point)
    return out


def _bearing_gap(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def label_posts(points: list[EgoPoint], predicted: tuple[np.ndarray, np.ndarray] | None, goal_width: float,
                gate_deg: float = 12.0) -> tuple[EgoPoint | None, EgoPoint | None, int]:
    """(left, right, number unlabelled) from the detected post points (see the module docstring)."""
    if len(points) > 2:
        # More candidates than posts (a reflection, a yellow object): keep the two most confident.
        points = sorted(points, key=lambda p: -p.confidence)[:2]
    if not points:
        return None, None, 0
    if predicted is not None:
        gate = math.radians(gate_deg)
        pl, pr = (math.atan2(float(q[1]), float(q[0])) for q in predicted)
        left = right = None
        if len(points) == 2:
            a, b = points
            keep = _bearing_gap(a.angle, pl) + _bearing_gap(b.angle, pr)
            swap = _bearing_gap(b.angle, pl) + _bearing_gap(a.angle, pr)
            left, right = (a, b) if keep <= swap else (b, a)
        else:
            (p,) = points
            left, right = (p, None) if _bearing_gap(p.angle, pl) <= _bearing_gap(p.angle, pr) else (None, p)
        # A post far from where the prediction puts it is something else (or the prior is wrong): do not label it.
        if left is not None and _bearing_gap(left.angle, pl) > gate:
            left = None
        if right is not None and _bearing_gap(right.angle, pr) > gate:
            right = None
        return left, right, len(points) - (left is not None) - (right is not None)
    if len(points) == 2:
        a, b = sorted(points, key=lambda p: -p.angle)
        # Two posts much nearer or farther apart than the goal is wide are not this goal's pair: trust them less.
        sep = math.hypot(a.xy[0] - b.xy[0], a.xy[1] - b.xy[1])
        factor = math.exp(-abs(math.log(max(sep, 1e-6) / goal_width)) / 0.3)
        a = EgoPoint(a.xy, a.confidence * factor, a.pixel)
        b = EgoPoint(b.xy, b.confidence * factor, b.pixel)
        return a, b, 0
    return None, None, 1


def post_priors(pose: np.ndarray | None, field: FieldParams) -> dict[str, tuple[np.ndarray, np.ndarray] | np.ndarray]:
    """`ego_measurement`'s labelling priors from a pose estimate (x, y, heading; None or a NaN heading: no prior): both
    goals' map posts (tasks.field.goal_posts) seen from it, and the ego normals from their goal lines into the field."""
    if pose is None or not np.isfinite(pose[2]):
        return {}
    pose = np.asarray(pose, dtype=np.float64)
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    to_ego = np.array([[c, s], [-s, c]])
    out: dict[str, tuple[np.ndarray, np.ndarray] | np.ndarray] = {}
    for goal, posts_key, normal_key in (("opponent_goal", "predicted_posts", "goal_normal"),
                                        ("own_goal", "predicted_own_posts", "own_goal_normal")):
        left, right = (to_ego @ (np.asarray(p) - pose[:2]) for p in goal_posts(field, goal))
        out[posts_key] = (left, right)
        out[normal_key] = to_ego @ np.array([-float(GOALS[goal]), 0.0])  # the goal line's normal into the field
    return out


def ego_measurement(det: Detections, cam: CameraModel, *, ball_radius: float, post_radius: float, goal_width: float,
                    post_height: float | None = None, limits: Limits = Limits(),
                    predicted_posts: tuple[np.ndarray, np.ndarray] | None = None,
                    goal_normal: np.ndarray | None = None,
                    predicted_own_posts: tuple[np.ndarray, np.ndarray] | None = None,
                    own_goal_normal: np.ndarray | None = None, **attitude: float) -> EgoMeasurement:
    """Everything one frame tells: the ball and both goals' labelled posts in the ego frame (the own goal's with its
    own prediction and normal). With `post_height` (the goals' height), a post blob whose top is in view and stands
    less than half that high (`PostBlob.top_height`) is dropped."""
    check_frame_size(det.width, det.height, cam.intrinsics, "ego_measurement: the detections' frame")
    ball = ball_ego(det, cam, ball_radius, limits, **attitude)
    labelled, unlabelled = [], 0
    for blobs, predicted, normal in ((det.posts, predicted_posts, goal_normal),
                                     (det.own_posts, predicted_own_posts, own_goal_normal)):
        points = _post_points(blobs, cam, post_radius, limits, normal, post_height, **attitude)
        left, right, n = label_posts(points, predicted, goal_width, limits.label_gate_deg)
        labelled += [p if p is not None and p.confidence >= limits.min_confidence else None for p in (left, right)]
        unlabelled += n
    left, right, own_left, own_right = labelled
    return EgoMeasurement(ball, left, right, unlabelled, own_left_post=own_left, own_right_post=own_right)
