"""The ball's scoring rules (paper §7), on ball positions alone: shared by the simulation and the real robot.

numpy only, so the hardware side can use them without MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np

from tasks.field import FieldParams

# The paper's rewards and episode length (§7), the same in the simulation (tasks/soccer.py) and on the robot
# (tasks/hardware/robot_env.py): declared here, numpy-free, so the robot's side reads them without loading MuJoCo.
TIME_LIMIT = 300.0  # s of simulated (or robot) time per episode
STEP_REWARD = -1.0  # each action
# The event that ends an episode, added to its action's -1. The fall is not one of the paper's outcomes: a simulated
# biped can fall, and a fall ends the episode as a failure does.
EVENT_REWARD = {"success": 1000.0, "failure": -400.0, "fall": -400.0}


def ball_in_goal(ball_xy: np.ndarray, field: FieldParams) -> np.ndarray:
    """Ball entirely inside the opponent goal: past the goal line by a radius, and within the side nets. Batched (..., 2).

    The side nets stand on the posts' centre lines (|y| = goal_width / 2), so a ball whose centre is past the line and
    less than a radius inside them is in the goal; the posts themselves keep it from there at the mouth.
    """
    ball_xy = np.asarray(ball_xy, dtype=np.float64)
    x, y, r = ball_xy[..., 0], ball_xy[..., 1], field.ball_radius
    return (x > field.half_length + r) & (np.abs(y) < 0.5 * field.goal_width - r)


def ball_out(ball_xy: np.ndarray, field: FieldParams) -> np.ndarray:
    """Ball entirely outside the field and not in the opponent goal: beyond a line by more than its radius."""
    ball_xy = np.asarray(ball_xy, dtype=np.float64)
    x, y, r = ball_xy[..., 0], ball_xy[..., 1], field.ball_radius
    beyond = (np.abs(x) > field.half_length + r) | (np.abs(y) > field.half_width + r)
    return beyond & ~ball_in_goal(ball_xy, field)


def ball_event(ball_xy: np.ndarray, field: FieldParams, margin: float = 0.0) -> str | None:
    """"success", "failure" or None for one ball position. With `margin` (m, for an estimate: a multiple of its standard
    deviation) an event is called only if it holds for every ball within `margin` of the position on each axis."""
    x, y = (float(v) for v in np.asarray(ball_xy, dtype=np.float64)[:2])
    if ball_in_goal(np.array([x - margin, abs(y) + margin]), field):
        return "success"
    # The box's corner nearest the field is out (and, by `ball_out`, not in the goal): then no ball in the box is in
    # the goal either, since every one of them is at least as far out across the same side line or beside the goal.
    if ball_out(np.array([math.copysign(max(abs(x) - margin, 0.0), x), math.copysign(max(abs(y) - margin, 0.0), y)]),
                field):
        return "failure"
    return None
