"""The 27-variable state: hand-computed values, batching, and the mirror symmetry."""

import math

import numpy as np
import pytest

from tasks import state as S
from tasks.field import FieldParams, goal_posts

POSTS = (np.array([2.25, 0.75]), np.array([2.25, -0.75]))


def test_hand_computed_values():
    # Robot at the origin facing +y (heading 90 deg); ball 1 m ahead of it; goal centre at (2.25, 0).
    s = S.compute_state([0.0, 0.0], math.pi / 2, [0.0, 1.0], *POSTS)
    v = dict(zip(S.STATE_NAMES, s, strict=True))
    assert v["ball_angle"] == pytest.approx(0.0)
    assert v["ball_dist"] == pytest.approx(1.0)
    assert v["ball_x_ego"] == pytest.approx(1.0) and v["ball_y_ego"] == pytest.approx(0.0, abs=1e-12)
    assert v["goal_dist"] == pytest.approx(2.25)
    assert v["goal_angle"] == pytest.approx(-math.pi / 2)  # the goal is on the robot's right
    assert v["goal_x_ego"] == pytest.approx(0.0, abs=1e-12) and v["goal_y_ego"] == pytest.approx(-2.25)
    assert v["left_post_angle"] == pytest.approx(math.atan2(-2.25, 0.75))
    assert v["right_post_angle"] == pytest.approx(math.atan2(-2.25, -0.75))
    assert v["sqrt_ball_dist"] == pytest.approx(1.0) and v["sqrt_goal_dist"] == pytest.approx(1.5)
    assert v["ball_goal_dist"] == pytest.approx(math.hypot(2.25, 1.0))
    # the direction from the ball to the goal, egocentric: ball (1, 0), goal (0, -2.25) in the robot's frame
    assert v["ball_goal_angle"] == pytest.approx(math.atan2(-2.25, -1.0))
    assert v["goal_aperture"] == pytest.approx(2 * math.atan2(0.75, 2.25))
    assert v["approach_angle"] == pytest.approx(math.atan2(-2.25, -1.0))


def test_batch_matches_single():
    rng = np.random.default_rng(0)
    robot, heading, ball = rng.uniform(-2, 2, (50, 2)), rng.uniform(-4, 4, 50), rng.uniform(-2, 2, (50, 2))
    batch = S.compute_state(robot, heading, ball, *POSTS)
    single = np.stack([S.compute_state(robot[i], heading[i], ball[i], *POSTS) for i in range(50)])
    np.testing.assert_allclose(batch, single, rtol=0, atol=1e-12)
    assert batch.shape == (50, S.STATE_DIM)


def test_mirror_is_the_mirrored_world():
    rng = np.random.default_rng(1)
    for _ in range(100):
        robot, heading, ball = rng.uniform(-2, 2, 2), rng.uniform(-3, 3), rng.uniform(-2, 2, 2)
        flip = np.array([1.0, -1.0])
        s = S.compute_state(robot, heading, ball, *POSTS)
        # In the mirrored world the left post is the mirror image of the right one.
        m = S.compute_state(robot * flip, -heading, ball * flip, POSTS[1] * flip, POSTS[0] * flip)
        np.testing.assert_allclose(S.mirror(s), m, atol=1e-9)
        np.testing.assert_array_equal(S.mirror(S.mirror(s)), s)


def test_index_groups_are_five_distinct_variables():
    assert len(S.INDEX_GROUPS) == 7
    for group in S.INDEX_GROUPS.values():
        assert len(set(group)) == 5
    assert S.MIRROR_SIGN[S.MIRROR_HALF_INDEX] == -1.0
    assert np.all(S.STATE_LOW < S.STATE_HIGH)


def test_hand_computed_values_off_centre():
    # Robot at (1.25, 0.75) after one full turn (facing +x), so the left post is 1 m straight ahead; ball 0.5 m to its
    # right. Every variable, from the geometry alone.
    s = S.compute_state([1.25, 0.75], 2 * math.pi, [1.25, 0.25], *POSTS)
    v = dict(zip(S.STATE_NAMES, s, strict=True))
    ball, goal, lp, rp = (0.0, -0.5), (1.0, -0.75), (1.0, 0.0), (1.0, -1.5)  # egocentric (x ahead, y left)
    want = {
        "ball_angle": -math.pi / 2, "ball_dist": 0.5,
        "left_post_angle": 0.0, "right_post_angle": math.atan2(-1.5, 1.0),
        "goal_dist": 1.25, "goal_angle": math.atan2(-0.75, 1.0),
        "left_post_dist": 1.0, "right_post_dist": math.hypot(1.0, 1.5),
        "ball_x_ego": ball[0], "ball_y_ego": ball[1], "goal_x_ego": goal[0], "goal_y_ego": goal[1],
        "left_post_x_ego": lp[0], "left_post_y_ego": lp[1], "right_post_x_ego": rp[0], "right_post_y_ego": rp[1],
        "robot_x": 1.25, "robot_y": 0.75, "robot_heading": 0.0, "ball_x": 1.25, "ball_y": 0.25,
        "sqrt_ball_dist": math.sqrt(0.5), "sqrt_goal_dist": math.sqrt(1.25),
        "ball_goal_dist": math.hypot(1.0, 0.25), "ball_goal_angle": math.atan2(-0.25, 1.0),
        "goal_aperture": math.atan2(1.5, 1.0), "approach_angle": math.atan2(-0.25, 1.0) + math.pi / 2,
    }
    assert want.keys() == v.keys()
    for name, value in want.items():
        assert v[name] == pytest.approx(value, abs=1e-12), name


def test_ranges_hold_every_state_on_the_field():
    f = FieldParams()
    lo, hi = dict(zip(S.STATE_NAMES, S.STATE_LOW, strict=True)), dict(zip(S.STATE_NAMES, S.STATE_HIGH, strict=True))
    # allocentric positions span the carpet: the field and its margins
    for name in ("robot_x", "ball_x"):
        assert (lo[name], hi[name]) == (-(f.half_length + f.margin), f.half_length + f.margin)
    for name in ("robot_y", "ball_y"):
        assert (lo[name], hi[name]) == (-(f.half_width + f.margin), f.half_width + f.margin)
    for name in ("ball", "goal"):  # the square roots partition the square roots of the distances' range
        assert (lo[f"sqrt_{name}_dist"], hi[f"sqrt_{name}_dist"]) == (0.0, math.sqrt(hi[f"{name}_dist"]))
    # A robot and a ball anywhere inside the lines, the robot after any number of turns, read unclipped: the
    # field's opposite corners are the farthest apart, and every angle is wrapped to [-pi, pi).
    rng = np.random.default_rng(4)
    inside = np.array([f.half_length, f.half_width])
    robot = np.concatenate([[[-1, 1], [1, -1], [-1, -1]] * inside, rng.uniform(-inside, inside, (500, 2))])
    ball = np.concatenate([[[1, -1], [-1, 1], [1, 1]] * inside, rng.uniform(-inside, inside, (500, 2))])
    heading = np.concatenate([[0.0, 3 * math.pi, -7.0], rng.uniform(-20, 20, 500)])
    states = S.compute_state(robot, heading, ball, *(np.array(p) for p in goal_posts(f)))
    for i, name in enumerate(S.STATE_NAMES):
        assert np.all(states[:, i] >= S.STATE_LOW[i]) and np.all(states[:, i] <= S.STATE_HIGH[i]), name
        if S.STATE_LOW[i] == -math.pi:
            assert S.STATE_HIGH[i] == math.pi and np.all(states[:, i] < math.pi), name
    assert states[:, S.INDEX["ball_dist"]].max() == pytest.approx(math.hypot(f.length, f.width))


def test_each_minimal_representation_fixes_the_robot_and_the_ball():
    # Paper §6: five independent variables that fix the ball and the goal relative to the robot. The configuration
    # has five degrees of freedom (robot x, y, heading; ball x, y), so each representation's Jacobian has full rank.
    rng = np.random.default_rng(5)

    def state(c):
        return S.compute_state(c[:2], c[2], c[3:], *POSTS)

    h = 1e-6
    for _ in range(50):
        c = np.concatenate([rng.uniform([-2, -1.4], [1.8, 1.4]), [rng.uniform(-3, 3)], rng.uniform([-2, -1.4], [1.8, 1.4])])
        jac = np.stack([(state(c + h * e) - state(c - h * e)) / (2 * h) for e in np.eye(5)], axis=1)
        for name, group in S.INDEX_GROUPS.items():
            sv = np.linalg.svd(jac[list(group)], compute_uv=False)
            assert sv[-1] > 1e-6 * sv[0], (name, c)
