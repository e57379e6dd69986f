"""The paper's 27-variable redundant state, computed from world measurements.

This module is the one place that holds the formulas (paper §6). The simulation feeds it ground truth or camera estimates,
the real robot feeds it perception; nothing else keeps a copy. It imports numpy only, so the hardware side and any learner
may use it as plain data.

Frame conventions (the field frame): origin at the centre spot, +x towards the opponent goal, +y to the left when facing
it, heading measured counter-clockwise from +x. Egocentric coordinates put the robot at the origin looking along +x.
"Left post" is the post at +y, which is on the robot's left when it faces the goal.

| idx | name                 | unit | range          | meaning                                                       |
|-----|----------------------|------|----------------|---------------------------------------------------------------|
| 0   | ball_angle           | rad  | [-pi, pi]      | bearing of the ball                                           |
| 1   | ball_dist            | m    | [0, 6]         | distance to the ball                                          |
| 2   | left_post_angle      | rad  | [-pi, pi]      | bearing of the left (+y) post                                 |
| 3   | right_post_angle     | rad  | [-pi, pi]      | bearing of the right (-y) post                                |
| 4   | goal_dist            | m    | [0, 6]         | distance to the goal centre (midpoint of the posts)           |
| 5   | goal_angle           | rad  | [-pi, pi]      | bearing of the goal centre                                    |
| 6   | left_post_dist       | m    | [0, 6]         | distance to the left post                                     |
| 7   | right_post_dist      | m    | [0, 6]         | distance to the right post                                    |
| 8   | ball_x_ego           | m    | [-6, 6]        | ball ahead of the robot                                       |
| 9   | ball_y_ego           | m    | [-6, 6]        | ball to the robot's left                                      |
| 10  | goal_x_ego           | m    | [-6, 6]        | goal centre ahead                                             |
| 11  | goal_y_ego           | m    | [-6, 6]        | goal centre to the left                                       |
| 12  | left_post_x_ego      | m    | [-6, 6]        |                                                               |
| 13  | left_post_y_ego      | m    | [-6, 6]        |                                                               |
| 14  | right_post_x_ego     | m    | [-6, 6]        |                                                               |
| 15  | right_post_y_ego     | m    | [-6, 6]        |                                                               |
| 16  | robot_x              | m    | [-3, 3]        | allocentric robot position                                    |
| 17  | robot_y              | m    | [-2.25, 2.25]  |                                                               |
| 18  | robot_heading        | rad  | [-pi, pi]      |                                                               |
| 19  | ball_x               | m    | [-3, 3]        | allocentric ball position                                     |
| 20  | ball_y               | m    | [-2.25, 2.25]  |                                                               |
| 21  | sqrt_ball_dist       | m^.5 | [0, 2.45]      | square root of ball_dist                                      |
| 22  | sqrt_goal_dist       | m^.5 | [0, 2.45]      | square root of goal_dist                                      |
| 23  | ball_goal_dist       | m    | [0, 6]         | distance from the ball to the goal centre                     |
| 24  | ball_goal_angle      | rad  | [-pi, pi]      | direction from the ball to the goal centre, egocentric        |
| 25  | goal_aperture        | rad  | [-pi, pi]      | left_post_angle - right_post_angle (wrapped): goal's width    |
| 26  | approach_angle       | rad  | [-pi, pi]      | ball_goal_angle - ball_angle (wrapped): 0 when robot, ball and |
|     |                      |      |                | goal are in line with the robot behind the ball               |

Bearings come from arctan2, in [-pi, pi] (+pi where the target lies straight behind); the heading and differences of
angles are wrapped to [-pi, pi). The ranges are those the learner's features partition; values outside are clipped there.
"""

from __future__ import annotations

import numpy as np

STATE_NAMES: tuple[str, ...] = (
    "ball_angle",
    "ball_dist",
    "left_post_angle",
    "right_post_angle",
    "goal_dist",
    "goal_angle",
    "left_post_dist",
    "right_post_dist",
    "ball_x_ego",
    "ball_y_ego",
    "goal_x_ego",
    "goal_y_ego",
    "left_post_x_ego",
    "left_post_y_ego",
    "right_post_x_ego",
    "right_post_y_ego",
    "robot_x",
    "robot_y",
    "robot_heading",
    "ball_x",
    "ball_y",
    "sqrt_ball_dist",
    "sqrt_goal_dist",
    "ball_goal_dist",
    "ball_goal_angle",
    "goal_aperture",
    "approach_angle",
)
STATE_DIM = len(STATE_NAMES)
INDEX: dict[str, int] = {name: i for i, name in enumerate(STATE_NAMES)}

_PI = np.pi
_D = 6.0  # the longest distance on a 4.5 m x 3 m field with margins is about 5.6 m
_ANGLE = (-_PI, _PI)
_RANGES: dict[str, tuple[float, float]] = {
    "ball_dist": (0.0, _D),
    "goal_dist": (0.0, _D),
    "left_post_dist": (0.0, _D),
    "right_post_dist": (0.0, _D),
    "ball_goal_dist": (0.0, _D),
    "robot_x": (-3.0, 3.0),
    "ball_x": (-3.0, 3.0),
    "robot_y": (-2.25, 2.25),
    "ball_y": (-2.25, 2.25),
    "sqrt_ball_dist": (0.0, float(np.sqrt(_D))),
    "sqrt_goal_dist": (0.0, float(np.sqrt(_D))),
}
for _name in STATE_NAMES:
    if _name.endswith("_ego"):
        _RANGES[_name] = (-_D, _D)
    elif _name not in _RANGES:
        _RANGES[_name] = _ANGLE
STATE_LOW = np.array([_RANGES[n][0] for n in STATE_NAMES], dtype=np.float64)
STATE_HIGH = np.array([_RANGES[n][1] for n in STATE_NAMES], dtype=np.float64)

# Minimal representations (paper §6): five independent variables that fix the ball and the goal relative to the robot,
# goal orientation included. The learner builds a generic feature on every 2- and 3-subset of each (7 x 20 = 140).
MINIMAL_REPRESENTATIONS: dict[str, tuple[str, ...]] = {
    "ego_polar": ("ball_angle", "ball_dist", "left_post_angle", "right_post_angle", "goal_dist"),
    "ego_polar_sqrt": ("ball_angle", "sqrt_ball_dist", "left_post_angle", "right_post_angle", "sqrt_goal_dist"),
    "ego_cartesian": ("ball_x_ego", "ball_y_ego", "goal_x_ego", "goal_y_ego", "robot_heading"),
    "allocentric": ("robot_x", "robot_y", "robot_heading", "ball_x", "ball_y"),
    "ego_goal_polar": ("ball_angle", "ball_dist", "goal_angle", "goal_dist", "robot_heading"),
    "ball_goal": ("ball_angle", "ball_dist", "ball_goal_dist", "approach_angle", "robot_heading"),
    "ego_mixed": ("ball_x_ego", "ball_y_ego", "left_post_angle", "right_post_angle", "goal_dist"),
}
INDEX_GROUPS: dict[str, tuple[int, ...]] = {
    key: tuple(INDEX[n] for n in names) for key, names in MINIMAL_REPRESENTATIONS.items()
}

# Mirroring along the field's long axis (y -> -y): mirror(s)[i] = MIRROR_SIGN[i] * s[MIRROR_PERM[i]].
# Bearings and y coordinates change sign, and the left and right posts swap.
_SWAP = {"left_post_angle": "right_post_angle", "left_post_dist": "right_post_dist",
         "left_post_x_ego": "right_post_x_ego", "left_post_y_ego": "right_post_y_ego"}
_SWAP.update({v: k for k, v in _SWAP.items()})
_ODD = {"ball_angle", "left_post_angle", "right_post_angle", "goal_angle", "ball_y_ego", "goal_y_ego",
        "left_post_y_ego", "right_post_y_ego", "robot_y", "robot_heading", "ball_y", "ball_goal_angle",
        "approach_angle"}
MIRROR_PERM = np.array([INDEX[_SWAP.get(n, n)] for n in STATE_NAMES], dtype=np.int64)
MIRROR_SIGN = np.array([-1.0 if n in _ODD else 1.0 for n in STATE_NAMES], dtype=np.float64)
# A mirror-odd variable that splits the state space into the two halves the symmetry maps onto each other.
MIRROR_HALF_INDEX = INDEX["ball_y_ego"]


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(a) + _PI) % (2.0 * _PI) - _PI


def pose_displacement(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """(..., 3): the move from pose `before` to pose `after` (..., 3: x, y in m, heading in rad, field frame) in
    `before`'s frame: dx forward, dy left (m), dyaw counter-clockwise (deg, wrapped to [-180, 180)). The frame and
    units of the primitive table (tasks.calibrate) and of a robot's calibration (tasks.hardware.calibrate)."""
    before, after = np.asarray(before, dtype=np.float64), np.asarray(after, dtype=np.float64)
    d = after[..., :2] - before[..., :2]
    c, s = np.cos(before[..., 2]), np.sin(before[..., 2])
    dyaw = wrap_angle(after[..., 2] - before[..., 2])
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], np.degrees(dyaw)], axis=-1)


def mirror(state: np.ndarray) -> np.ndarray:
    """Mirror one state or a batch (..., 27) along the field's long axis."""
    state = np.asarray(state, dtype=np.float64)
    # A pure permutation and sign flip, so mirror(mirror(s)) == s holds bit for bit.
    return state[..., MIRROR_PERM] * MIRROR_SIGN


def compute_state(
    robot_xy: np.ndarray,
    robot_heading: np.ndarray | float,
    ball_xy: np.ndarray,
    left_post_xy: np.ndarray,
    right_post_xy: np.ndarray,
) -> np.ndarray:
    """Compute the 27 state variables from world measurements in the field frame.

    Every argument may carry leading batch dimensions: `robot_xy`, `ball_xy` and the posts are (..., 2), the heading is (...).
    Returns float64 (..., 27).
    """
    robot_xy = np.asarray(robot_xy, dtype=np.float64)
    ball_xy = np.asarray(ball_xy, dtype=np.float64)
    lp = np.asarray(left_post_xy, dtype=np.float64)
    rp = np.asarray(right_post_xy, dtype=np.float64)
    heading = wrap_angle(np.asarray(robot_heading, dtype=np.float64))
    shape = np.broadcast_shapes(robot_xy.shape[:-1], ball_xy.shape[:-1], lp.shape[:-1], rp.shape[:-1], heading.shape)
    goal = 0.5 * (lp + rp)
    c, s = np.cos(heading), np.sin(heading)

    def ego(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = p - robot_xy
        return c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]

    bx, by = ego(ball_xy)
    gx, gy = ego(goal)
    lx, ly = ego(lp)
    rx, ry = ego(rp)
    ball_angle = np.arctan2(by, bx)
    ball_dist = np.hypot(bx, by)
    lpa, rpa = np.arctan2(ly, lx), np.arctan2(ry, rx)
    goal_dist = np.hypot(gx, gy)
    bg_angle = np.arctan2(gy - by, gx - bx)
    out = np.empty(shape + (STATE_DIM,), dtype=np.float64)
    cols = (
        ball_angle, ball_dist, lpa, rpa, goal_dist, np.arctan2(gy, gx), np.hypot(lx, ly), np.hypot(rx, ry),
        bx, by, gx, gy, lx, ly, rx, ry,
        robot_xy[..., 0], robot_xy[..., 1], heading, ball_xy[..., 0], ball_xy[..., 1],
        np.sqrt(ball_dist), np.sqrt(goal_dist), np.hypot(gx - bx, gy - by), bg_angle,
        wrap_angle(lpa - rpa), wrap_angle(bg_angle - ball_angle),
    )
    for i, col in enumerate(cols):
        out[..., i] = col
    return out
