"""A goal's two posts: their points on the map, and the robot pose that a sighting of both fixes.

The world model (`world_model.py`) and the robot environment (`tasks/hardware/robot_env.py`) both localise from a
goal's two posts; the geometry lives here once, beside the rest of perception, and needs numpy only.
"""

from __future__ import annotations

import math

import numpy as np

from tasks.field import FieldParams, goal_posts


def post_positions(field: FieldParams, goal: str = "opponent_goal") -> tuple[np.ndarray, np.ndarray]:
    """Field positions of a goal's left and right posts on its goal line, as an attacker facing that goal sees them
    (`tasks.field.goal_posts`): the opponent goal's at (2.25, +0.75) and (2.25, -0.75) m by default, the own goal's at
    (-2.25, -0.75) and (-2.25, +0.75) m."""
    left, right = goal_posts(field, goal)
    return np.array(left), np.array(right)


def pose_from_posts(left_ego: np.ndarray, right_ego: np.ndarray, field: FieldParams,
                    goal: str = "opponent_goal") -> tuple[float, float, float]:
    """The robot pose that puts a goal's two posts, known in the field, where the robot sees them (egocentric)."""
    lw, rw = post_positions(field, goal)
    le, re = np.asarray(left_ego, float), np.asarray(right_ego, float)
    dw, de = rw - lw, re - le
    if np.hypot(*de) < 1e-6:
        # Imported here: `tasks.hardware`'s package would otherwise load with every world model, in the simulation too.
        from tasks.hardware.errors import PerceptionError

        raise PerceptionError("pose from posts: the two posts were measured at the same place")
    heading = math.atan2(dw[1], dw[0]) - math.atan2(de[1], de[0])
    c, s = math.cos(heading), math.sin(heading)
    rot = np.array([[c, -s], [s, c]])
    xy = 0.5 * ((lw - rot @ le) + (rw - rot @ re))
    return float(xy[0]), float(xy[1]), math.atan2(s, c)
