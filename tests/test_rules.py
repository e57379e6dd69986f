"""The ball rules shared by the simulation and the robot, on hand-picked positions."""

import numpy as np
import pytest

from tasks.field import FieldParams
from tasks.rules import ball_event, ball_in_goal, ball_out

F = FieldParams()


@pytest.mark.parametrize("xy, event", [
    ((2.25 + 0.04, 0.0), "success"),       # just past the line by more than a radius
    ((2.25 + 0.03, 0.0), None),            # on the line: not entirely inside
    ((2.6, 0.70), "success"),              # deep in the goal, beside the side net
    ((2.6, 0.73), "failure"),              # beyond the side net's line: outside the goal
    ((2.4, 1.0), "failure"),               # over the goal line beside the goal
    ((-2.3, 0.0), "failure"),              # the own goal counts as out
    ((0.0, 1.54), "failure"),              # over a touch line
    ((0.0, 1.52), None),                   # straddling the touch line
    ((0.0, 0.0), None),
])
def test_events(xy, event):
    assert ball_event(np.array(xy), F) == event


def test_batched_and_exclusive():
    grid = np.stack(np.meshgrid(np.linspace(-2.6, 2.6, 53), np.linspace(-1.8, 1.8, 37)), axis=-1)
    goal, out = ball_in_goal(grid, F), ball_out(grid, F)
    assert goal.shape == grid.shape[:-1] and goal.any() and out.any()
    assert not (goal & out).any()


def test_a_margin_calls_an_event_only_when_it_holds_around_the_estimate():
    just_in, just_out = np.array([2.30, 0.0]), np.array([0.0, 1.54])
    assert ball_event(just_in, F) == "success" and ball_event(just_in, F, margin=0.03) is None
    assert ball_event(np.array([2.40, 0.0]), F, margin=0.03) == "success"
    assert ball_event(np.array([2.40, 0.70]), F, margin=0.03) is None  # the side net is within the margin
    assert ball_event(just_out, F) == "failure" and ball_event(just_out, F, margin=0.02) is None
    assert ball_event(np.array([0.0, 1.60]), F, margin=0.02) == "failure"


def test_a_margin_event_holds_for_every_ball_in_its_box_and_is_called_whenever_it_does():
    # Against brute force: a dense grid over the box around each estimate, near the goal mouth, its side nets and a
    # corner, where the success and failure regions touch.
    rng = np.random.default_rng(0)
    offsets = np.stack(np.meshgrid(np.linspace(-1, 1, 21), np.linspace(-1, 1, 21)), axis=-1).reshape(-1, 2)
    called = {"success": 0, "failure": 0}
    for _ in range(2000):
        xy = np.array([rng.uniform(2.1, 2.9), rng.uniform(-1.7, 1.7)])
        margin = rng.uniform(0.0, 0.15)
        box = xy + margin * offsets
        everywhere = {"success": ball_in_goal(box, F).all(), "failure": ball_out(box, F).all()}
        event = ball_event(xy, F, margin)
        if event is not None:
            called[event] += 1
            assert everywhere[event], (xy, margin, event)
        else:
            assert not everywhere["success"] and not everywhere["failure"], (xy, margin)
    assert min(called.values()) > 100
