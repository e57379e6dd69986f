"""The world model's filters on synthetic measurements with known noise (numpy only, no simulation)."""

import math
import re

import numpy as np
import pytest

from tasks.assets import models_dir
from tasks.perception.world_model import PRIMITIVE_ODOMETRY, READY_TURN, WorldModel

TURN_LEFT, WALK_FORWARD = 3, 0


def _ego(p, pose):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = np.asarray(p) - pose[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def _move(pose, action, rng, sd_scale=1.0):
    mean, sd = (np.asarray(v) for v in PRIMITIVE_ODOMETRY[action])
    d = mean + rng.normal(0.0, sd * sd_scale)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([pose[0] + c * d[0] - s * d[1], pose[1] + s * d[0] + c * d[1], pose[2] + d[2]])


def test_odometry_is_the_readme_primitive_table():
    text = (models_dir() / "robosapien" / "README.md").read_text()
    for action, (mean, sd) in PRIMITIVE_ODOMETRY.items():
        row = re.search(rf"^\| {action} \w+ \| (.+?) \| \d+/\d+ \|$", text, re.M)
        assert row, f"no table row for action {action}"
        dx, dxs, dy, dys, dyaw, dyaws = (float(v) for v in row.group(1).split(" | "))
        assert (100 * mean[0], 100 * mean[1], math.degrees(mean[2])) == pytest.approx((dx, dy, dyaw), abs=0.051)
        assert (100 * sd[0], 100 * sd[1], math.degrees(sd[2])) == pytest.approx((dxs, dys, dyaws), abs=0.051)


def test_odometry_is_what_the_simulated_primitives_do():
    # The table is the motion model of every belief; measured again here, from 10 random starts per primitive, each
    # mean must agree with it within 4 of the table's standard errors and the table's rounding (1 mm, 0.1 deg).
    from tasks.calibrate import measure_primitives
    from tasks.gait import ACTION_NAMES

    measured = measure_primitives(10, seed=0)
    assert measured["falls"] == 0
    for action, (mean, sd) in PRIMITIVE_ODOMETRY.items():
        got = np.asarray(measured["primitives"][ACTION_NAMES[action]]["mean"])  # cm, cm, deg
        want = np.array([100 * mean[0], 100 * mean[1], math.degrees(mean[2])])
        tol = 4 * np.array([100 * sd[0], 100 * sd[1], math.degrees(sd[2])]) / math.sqrt(10) + 0.1
        assert np.all(np.abs(got - want) <= tol), (ACTION_NAMES[action], got, want, tol)


def test_the_filter_converges_on_noisy_post_measurements():
    rng = np.random.default_rng(0)
    wm = WorldModel()
    truth = np.array([-0.5, 0.3, 0.1])
    wm.reset(robot_pose=(-0.2, 0.1, 0.0))  # 36 cm and 6 deg off, but within what the prior allows for
    wm.pose_cov = np.diag([0.3**2, 0.3**2, math.radians(10) ** 2])
    sd = 0.03
    errors = []
    for _ in range(30):
        left, right = (_ego(p, truth) + rng.normal(0, sd, 2) for p in wm.posts)
        wm.update(left_post_ego=left, right_post_ego=right)
        errors.append(np.hypot(*(wm.pose[:2] - truth[:2])))
    assert errors[-1] < 0.05 and abs(wm.pose[2] - truth[2]) < math.radians(2)
    assert errors[-1] < 0.2 * errors[0] or errors[0] < 0.05
    # The estimate is consistent: its stated spread covers the error.
    assert np.all(np.abs(wm.pose - truth) < 4 * wm.pose_sd + 1e-3)


def test_odometry_alone_predicts_and_grows_the_uncertainty():
    rng = np.random.default_rng(1)
    wm = WorldModel()
    truth = np.array([-0.6, 0.0, 0.0])
    wm.reset(robot_pose=tuple(truth))
    sds = [wm.pose_sd.copy()]
    for a in (WALK_FORWARD, WALK_FORWARD, TURN_LEFT, WALK_FORWARD):
        truth = _move(truth, a, rng)
        wm.update(odometry=a)
        sds.append(wm.pose_sd.copy())
    assert np.hypot(*(wm.pose[:2] - truth[:2])) < 0.05
    assert all(np.all(b >= a) for a, b in zip(sds[:-1], sds[1:], strict=True))


def test_the_ball_estimate_follows_a_ball_pushed_out_of_view():
    wm = WorldModel()
    pose = np.array([-0.6, 0.0, 0.0])
    wm.reset(robot_pose=tuple(pose))
    wm.update(ball_ego=(0.11, 0.01))  # at the toes
    sd0 = wm.ball_sd
    rng = np.random.default_rng(2)
    for _ in range(4):  # four forward walks; the ball is never seen again
        pose = _move(pose, WALK_FORWARD, rng)
        wm.update(odometry=WALK_FORWARD)
    # A pushed ball stays just ahead of the toes: about 10 cm ahead of the trunk, not 4 walks behind the robot.
    ego = wm.ball_ego()
    assert 0.05 < ego[0] < 0.2 and abs(ego[1]) < 0.05
    assert wm.ball[0] > -0.6 + 3 * 0.11
    assert wm.ball_sd > sd0  # predicted, with growing uncertainty


def test_a_ball_beside_the_walk_is_not_pushed():
    wm = WorldModel()
    wm.reset(robot_pose=(-0.6, 0.0, 0.0))
    wm.update(ball_ego=(0.3, 0.3))
    before = wm.ball.copy()
    wm.update(odometry=WALK_FORWARD)
    np.testing.assert_allclose(wm.ball, before)


def test_a_ball_inside_the_walks_corridor_is_pushed_to_the_toes():
    # The corridor is the feet's outer edges plus the ball's radius (`foot_half_width`): a ball 7.5 cm off the
    # centre line, in front of the feet, is swept ahead of the toes, keeping its place across them.
    wm = WorldModel()
    p = wm.params
    wm.reset(robot_pose=(-0.6, 0.0, 0.0))
    y = 0.75 * p.foot_half_width
    wm.update(ball_ego=(0.15, y))
    across = wm.ball_ego()[1]  # the fix, fused with the prior
    assert across == pytest.approx(y, abs=0.001)
    wm.update(odometry=WALK_FORWARD)
    ego = wm.ball_ego()
    assert ego[0] == pytest.approx(p.toe_x + p.push_ahead, abs=1e-9)
    assert ego[1] == pytest.approx(across, abs=1e-9)


def test_a_ball_fix_inside_the_feet_is_moved_to_the_toes():
    # A state constraint: the ball cannot overlap the robot, so a fix under the feet is put just ahead of the toes.
    wm = WorldModel()
    wm.reset(robot_pose=(-0.6, 0.0, 0.0))
    wm.update(ball_ego=(0.06, 0.0))
    ego = wm.ball_ego()
    assert ego[0] == pytest.approx(wm.params.toe_x + wm.field.ball_radius, abs=1e-9)
    assert ego[1] == pytest.approx(0.0, abs=1e-9)


def _ball_fix_gate_distance(wm: WorldModel, ego_x: float) -> float:
    """How far along x a fix at ego (ego_x, 0) may lie from the estimate and still pass the ball's 99.9 % gate, for a
    belief whose pose is exact: the chi-square quantile of 2 degrees of freedom, -2 ln(0.001), over the estimate's and
    the fix's variance (`ball_sd` + `ball_sd_per_m` x range)."""
    sd = wm.params.ball_sd + wm.params.ball_sd_per_m * ego_x
    return math.sqrt(-2 * math.log(0.001) * (wm.ball_cov[0, 0] + sd**2))


@pytest.mark.parametrize("factor, accepted", [(0.97, True), (1.03, False)])
def test_the_ball_gate_is_the_99_9_percent_ellipse(factor, accepted):
    wm = WorldModel()
    wm.reset(robot_pose=(-0.6, 0.0, 0.0))
    wm.pose_cov = np.eye(3) * 1e-12  # the pose known exactly: only the ball's and the fix's spread count
    for _ in range(5):
        wm.update(ball_ego=(0.4, 0.0))
    before = wm.ball.copy()
    # the fix at x0 + d must be d from the estimate with the fix's own range: solve d = gate(x0 + d) by iteration
    x0, d = float(wm.ball_ego()[0]), 0.1
    for _ in range(50):
        d = factor * _ball_fix_gate_distance(wm, x0 + d)
    wm.update(ball_ego=(x0 + d, 0.0))
    assert (wm.rejections == 0) == accepted
    assert np.array_equal(wm.ball, before) != accepted


def test_an_uncertain_pose_widens_the_ball_gate():
    # The pose's uncertainty moves a fix's field position too, so a lost robot believes a ball 30 cm from its estimate
    # where a localised one refuses it as a false detection.
    for pose_sd, accepted in ((0.01, False), (0.3, True)):
        wm = WorldModel()
        wm.reset(robot_pose=(-0.6, 0.0, 0.0))
        for _ in range(5):
            wm.update(ball_ego=(0.4, 0.0))
        wm.pose_cov = np.diag([pose_sd**2, pose_sd**2, math.radians(2.0) ** 2])
        wm.update(ball_ego=(0.7, 0.0))
        assert (wm.rejections == 0) == accepted, pose_sd


def test_localisation_recovers_from_a_kidnapped_pose():
    rng = np.random.default_rng(3)
    wm = WorldModel()
    wm.reset(robot_pose=(-0.6, 0.0, 0.0))  # it believes it is at the scoring test's start ...
    truth = np.array([0.8, -0.7, 0.4])  # ... but was put down here
    for _ in range(6):
        left, right = (_ego(p, truth) + rng.normal(0, 0.02, 2) for p in wm.posts)
        wm.update(left_post_ego=left, right_post_ego=right)
    assert wm.kidnaps >= 1
    assert np.hypot(*(wm.pose[:2] - truth[:2])) < 0.05 and abs(wm.pose[2] - truth[2]) < math.radians(3)


def _marking_points_seen(wm, pose):
    """Exact ground points of the halfway line and the centre circle in view (0.25-2.5 m, +-60 deg), ego frame."""
    f, r = wm.field, wm.field.centre_circle_radius
    world = [(0.0, y) for y in np.linspace(-f.half_width, f.half_width, 60)]
    world += [(r * math.cos(a), r * math.sin(a)) for a in np.linspace(-math.pi, math.pi, 60, endpoint=False)]
    ego = np.array([_ego(p, pose) for p in world])
    dist, bearing = np.hypot(ego[:, 0], ego[:, 1]), np.arctan2(ego[:, 1], ego[:, 0])
    return ego[(dist > 0.25) & (dist < 2.5) & (np.abs(bearing) < math.radians(60))]


def test_an_unknown_start_is_placed_by_two_posts_not_by_field_lines_alone():
    """From "anywhere" every line point has some nearest marking: linearised at a wrong belief, lines alone locked the
    pose onto a wrong one with a centimetre spread. They wait for a pose; a goal's two posts give one."""
    rng = np.random.default_rng(5)
    wm = WorldModel()
    for _ in range(10):
        # Within 2.9 m of the yellow goal: its two posts place the robot within start_position_sd from there.
        truth = np.array([rng.uniform(-0.7, -0.2), rng.uniform(-0.8, 0.8), rng.uniform(-1.0, 1.0)])
        pts = _marking_points_seen(wm, truth)
        wm.reset()
        for _ in range(5):
            wm.update(line_points_ego=pts)
        assert wm.pose_sd[2] > math.radians(30) and wm.pose_sd[0] > 0.5  # still honest: unknown
        left, right = (_ego(p, truth) for p in wm.posts)
        wm.update(left_post_ego=left, right_post_ego=right, line_points_ego=pts)
        assert np.hypot(*(wm.pose[:2] - truth[:2])) < 0.05 and abs(wm.pose[2] - truth[2]) < math.radians(3)
        assert wm.kidnaps == 0  # an initialisation, not a kidnap


def test_an_unknown_start_waits_for_a_goal_seen_near_enough_to_place_it():
    """A far goal seen obliquely is a short baseline: a few centimetres on its posts turn the heading by degrees and
    move the robot by decimetres. Such a pair does not start the pose (its spread, carried through the geometry, is
    over `start_position_sd`); a nearer goal's does, with a spread that covers its error."""
    rng = np.random.default_rng(7)
    wm = WorldModel()
    far, near = np.array([1.57, 1.58, -2.4]), np.array([1.57, 1.58, -0.14])  # the own goal 4 m off, the yellow 1.7 m
    errors = []
    for _ in range(200):
        wm.reset()
        left, right = (_ego(p, far) + rng.normal(0, 0.03 + 0.03 * 4.0, 2) for p in wm.own_posts)
        wm.update(own_left_post_ego=left, own_right_post_ego=right)
        assert not wm.localised and wm.pose_sd[2] > math.radians(30)  # still unknown
        left, right = (_ego(p, near) + rng.normal(0, 0.03 + 0.03 * 1.7, 2) for p in wm.posts)
        wm.update(left_post_ego=left, right_post_ego=right)
        assert wm.localised and wm.position_sd < 0.2
        d = np.r_[wm.pose[:2] - near[:2], math.remainder(wm.pose[2] - near[2], 2 * math.pi)]
        errors.append(float(d @ np.linalg.solve(wm.pose_cov, d)))
    # The spread is honest: the squared Mahalanobis error of a 3-D Gaussian is under 11.34 in 99 % of the draws.
    assert np.mean(np.array(errors) < 11.34) > 0.95


def test_an_unknown_start_fuses_far_pairs_of_successive_frames():
    """Beside a goal its two posts are never in one frame, and the far goal's pair is too uncertain alone. The far
    pairs of successive frames, each moved by the odometry since, fuse into a start within `start_position_sd`, with
    a spread that covers its error. A false far pair disagrees with them: it restarts the fusion, and starts nothing."""
    rng = np.random.default_rng(11)
    wm = WorldModel()
    errors, frames = [], []
    for _ in range(200):
        truth = np.array([2.1, -0.6, math.pi - 0.35])  # beside the yellow goal, the own goal 4.4 m off
        wm.reset()
        for k in range(1, 9):
            if k == 2:  # a false pair, 1.5 m wide and 4 m off, where no goal is
                wm.update(own_left_post_ego=(3.6, 2.2), own_right_post_ego=(4.1, 0.8))
                assert wm.pose_sd[2] > math.radians(30)
            left, right = (_ego(p, truth) + rng.normal(0, 0.03 + 0.03 * 4.4, 2) for p in wm.own_posts)
            wm.update(own_left_post_ego=left, own_right_post_ego=right)
            if wm.localised or wm.position_sd <= wm.params.start_position_sd:
                break
            truth = _move(truth, TURN_LEFT, rng)
            wm.update(odometry=TURN_LEFT)
        frames.append(k)
        assert wm.position_sd <= wm.params.start_position_sd and wm.pose_sd[2] < math.radians(30)
        d = np.r_[wm.pose[:2] - truth[:2], math.remainder(wm.pose[2] - truth[2], 2 * math.pi)]
        errors.append(float(d @ np.linalg.solve(wm.pose_cov, d)))
    assert min(frames) >= 2  # never from one far pair
    # 99 % of a 3-D Gaussian's squared Mahalanobis errors are under 11.34. The fused spread is a little narrower than
    # its error (92 % here): each far fix's spread is linearised at its own measured posts (96 % for one alone).
    assert np.mean(np.array(errors) < 11.34) > 0.9


def test_ready_needs_the_pose_localised_and_the_ball_measured_and_the_ready_turn_is_turn_left():
    from tasks.gait import ACTION_NAMES

    assert ACTION_NAMES[READY_TURN] == "turn_left" and READY_TURN == TURN_LEFT
    wm = WorldModel()
    wm.reset()
    wm.update(ball_ego=(1.0, 0.2))
    assert not wm.ready  # a ball, but nowhere to put the robot
    truth = np.array([0.5, -0.3, 0.2])
    wm.reset(robot_pose=tuple(truth))
    assert wm.localised and not wm.ready  # placed, but the ball never seen
    wm.update(ball_ego=_ego((1.2, 0.0), truth))
    assert wm.ready
    for _ in range(3):
        wm.update(odometry=TURN_LEFT)
    assert wm.ready  # a ball out of view is predicted, and stays something to act on


def test_an_overhead_trackers_measurements_enter_in_the_field_frame():
    rng = np.random.default_rng(4)
    wm = WorldModel()
    wm.reset()  # the tracker tells where the robot is
    truth, ball = np.array([0.5, 0.2, 1.0]), np.array([1.0, 0.5])
    for _ in range(20):
        wm.update(robot_pose_field=truth + rng.normal(0, [0.05, 0.05, 0.08]), robot_pose_sd=(0.05, 0.05, 0.08),
                  ball_field=ball + rng.normal(0, 0.05, 2), ball_field_sd=0.05)
    assert np.hypot(*(wm.pose[:2] - truth[:2])) < 0.04 and np.hypot(*(wm.ball - ball)) < 0.04


def test_a_tracker_fix_far_from_the_belief_is_refused_and_a_second_that_agrees_moves_the_robot():
    """A marker misread had been fused: the belief went halfway, to a pose neither source supports, with a spread
    that claimed it known, and nothing was counted as refused."""
    wm = WorldModel()
    wm.reset(robot_pose=(0.0, 0.0, 0.0))
    far, sd = np.array([2.0, 1.0, 2.5]), (0.02, 0.02, 0.03)
    wm.update(robot_pose_field=far, robot_pose_sd=sd)
    np.testing.assert_array_equal(wm.pose, [0.0, 0.0, 0.0])  # refused: the belief stays where it was
    assert wm.rejections == 1 and wm.kidnaps == 0
    wm.update(robot_pose_field=(-1.0, 1.2, -2.0), robot_pose_sd=sd)  # another misread elsewhere: refused too
    assert wm.rejections == 2 and wm.kidnaps == 0 and np.allclose(wm.pose, 0.0)
    # The robot really was put down at `far`: seen there after a step, where the odometry moves the refused fix to.
    wm.update(robot_pose_field=far, robot_pose_sd=sd)
    moved = far + np.array([0.126 * np.cos(2.5), 0.126 * np.sin(2.5), 0.0])
    wm.update(odometry=WALK_FORWARD, robot_pose_field=moved, robot_pose_sd=sd)
    assert wm.kidnaps == 1 and np.allclose(wm.pose, moved) and np.sqrt(np.linalg.eigvalsh(wm.pose_cov[:2, :2])).max() < 0.03
    wm.update(robot_pose_field=moved + 0.01, robot_pose_sd=sd)  # from there on, fixes are fused as before
    assert wm.kidnaps == 1 and wm.rejections == 3 and np.allclose(wm.pose, moved + 0.005, atol=0.004)


def test_a_start_that_is_not_finite_numbers_is_refused():
    """reset took a NaN pose (poisoning the whole episode's belief) and a 2-number pose (an IndexError at the first
    step); a heading beyond a turn is kept wrapped."""
    wm = WorldModel()
    for kwargs, name in (({"robot_pose": (np.nan, 0.0, 0.0)}, "robot_pose"), ({"robot_pose": (1.0, 2.0)}, "robot_pose"),
                         ({"ball_xy": (np.nan, 0.0)}, "ball_xy"), ({"ball_xy": (1e300, 0.0)}, "ball_xy")):
        with pytest.raises(ValueError, match=f"^WorldModel.reset: {name} must be"):
            wm.reset(**kwargs)
    wm.reset(robot_pose=(0.5, 0.2, 10.0))
    assert wm.pose[2] == pytest.approx(10.0 - 4 * np.pi) and -np.pi <= wm.pose[2] < np.pi
    wm.reset(robot_pose=(0.5, 0.2, 0.1))
    assert wm.pose[2] == 0.1  # a heading in range is kept exactly


def test_bad_odometry():
    with pytest.raises(ValueError, match=r"^odometry must be an int in \[0, 4\) \(walk_forward, "):
        WorldModel().update(odometry=7)
    for flag in (True, np.True_):  # not walk_backward
        with pytest.raises(ValueError, match=r"^odometry must be an int in \[0, 4\)"):
            WorldModel().update(odometry=flag)
    wm = WorldModel()
    wm.reset(robot_pose=(0.0, 0.0, 0.0))
    wm.update(odometry=np.array(WALK_FORWARD))  # a 0-d integer array, as the envs take it
    assert wm.pose[0] == pytest.approx(PRIMITIVE_ODOMETRY[WALK_FORWARD][0][0])


@pytest.mark.parametrize("name, value", [("ball_ego", (np.nan, 0.0)), ("left_post_ego", (1.0, np.inf)),
                                         ("robot_pose_field", (np.nan, 0.0, 0.0)), ("ball_field", (0.0,)),
                                         ("line_points_ego", [[0.3, np.nan]]), ("line_points_ego", np.ones((2, 3))),
                                         ("right_post_ego", "near"), ("robot_pose_sd", (np.nan, 0.0, 0.0)),
                                         ("ball_field_sd", -0.1),
                                         # finite, beyond any field: an OverflowError had escaped the filter's squares
                                         ("ball_ego", (1e200, 0.0)), ("left_post_ego", (1e200, 0.0)),
                                         ("ball_field", (0.0, -60.0)), ("robot_pose_sd", (1e200, 0.0, 0.0))])
def test_a_measurement_that_is_not_finite_numbers_is_refused_before_the_filter_moves(name, value):
    wm = WorldModel()
    wm.reset(robot_pose=(-0.6, 0.0, 0.0), ball_xy=(0.0, 0.0))
    before = (wm.pose.copy(), wm.pose_cov.copy(), wm.ball.copy(), wm.ball_cov.copy())
    with pytest.raises(ValueError, match=f"WorldModel.update: {name} must be"):
        wm.update(odometry=WALK_FORWARD, **{name: value})
    for a, b in zip(before, (wm.pose, wm.pose_cov, wm.ball, wm.ball_cov), strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_spreads_stay_within_the_carpet_and_a_turn_when_nothing_is_seen():
    wm = WorldModel()
    wm.reset()
    for k in range(3000):  # unbounded, the pose's spread would reach 75 m
        wm.update(odometry=k % 4)
    carpet = 2 * max(wm.field.carpet_half_size)
    assert np.all(wm.pose_sd <= np.array([carpet, carpet, 2 * math.pi]) + 1e-9) and wm.ball_sd <= carpet * math.sqrt(2)
    assert max(wm.pose_sd[:2]) > 0.9 * carpet  # at the bound, not far below it
    assert np.all(np.linalg.eigvalsh(wm.pose_cov) >= -1e-9) and np.all(np.isfinite(wm.state()))


def test_a_robot_environments_measurement_feeds_the_same_filter():
    from tasks.hardware.perception import Measurement

    wm = WorldModel()
    wm.reset(robot_pose=(-0.6, 0.0, 0.0))
    truth = np.array([-0.58, 0.01, 0.02])
    left, right = (_ego(p, truth) for p in wm.posts)
    for _ in range(5):
        wm.update_from(Measurement(ball_ego=(0.4, 0.0), left_post_ego=tuple(left), right_post_ego=tuple(right)))
    assert np.hypot(*(wm.pose[:2] - truth[:2])) < 0.02
    np.testing.assert_allclose(wm.ball_ego(), (0.4, 0.0), atol=0.02)
    # A tracker's field-frame fixes; the ball's jump of 0.8 m is refused once (a false detection?), then believed.
    jump = Measurement(robot_pose=(-0.45, 0.0, 0.0), ball_xy=(0.5, 0.5))
    wm.update_from(jump, odometry=0)
    assert wm.pose_age == 0 and wm.ball_age == 1 and wm.rejections == 1
    wm.update_from(jump)
    assert wm.ball_age == 0 and np.hypot(*(wm.ball - (0.5, 0.5))) < 0.05


def test_camera_mode_never_reads_the_simulators_pose():
    import tasks

    env = tasks.load("scoring_test", seed=0, perception="camera", position=4)
    env.reset()

    def forbidden(*_args, **_kwargs):
        raise AssertionError("camera mode read the simulator's robot pose")

    env.physics.robot_pose = forbidden
    env.physics.measurements = forbidden
    for action in (0, 0, 3, 0):
        ts = env.step(action)
    wm = env.task.world_model
    assert wm.pose_age == 0  # the posts corrected the pose on the way
    assert np.allclose(ts.observation["state"], wm.state())


def test_the_own_goals_posts_fix_the_pose_too():
    """Facing away from the yellow goal, the blue posts (the map's own-goal posts, from FieldParams) correct the pose;
    a kidnapped robot facing them recovers; with `own_goal_posts` off they are ignored."""
    from dataclasses import replace

    from tasks.perception.world_model import WorldModelParams

    rng = np.random.default_rng(5)
    truth = np.array([-1.0, 0.3, math.pi - 0.2])
    np.testing.assert_allclose(WorldModel().own_posts, [[-2.25, -0.75], [-2.25, 0.75]])
    for own, kidnapped in ((True, False), (True, True), (False, False)):
        wm = WorldModel(params=replace(WorldModelParams(), own_goal_posts=own))
        start = (-0.6, 0.0, 0.0) if kidnapped else (-0.9, 0.4, math.pi - 0.15)
        wm.reset(robot_pose=start)
        if not kidnapped:  # 14 cm and 3 deg off, within what the prior allows for
            wm.pose_cov = np.diag([0.15**2, 0.15**2, math.radians(8) ** 2])
        for _ in range(6):
            left, right = (_ego(p, truth) + rng.normal(0, 0.02, 2) for p in wm.own_posts)
            wm.update(own_left_post_ego=left, own_right_post_ego=right)
        error = np.hypot(*(wm.pose[:2] - truth[:2]))
        if own:
            assert error < 0.05 and abs(wm.pose[2] - truth[2]) < math.radians(3), (kidnapped, wm.pose)
            assert wm.kidnaps == int(kidnapped)
        else:
            assert np.allclose(wm.pose, start) and wm.rejections == 0  # not even looked at


def _seen_ball(wm, ego=(0.4, 0.0), frames=5):
    for _ in range(frames):
        wm.update(ball_ego=ego)
    return wm.ball.copy()


def test_two_false_ball_fixes_at_unrelated_places_do_not_move_the_ball():
    """A post's blob in one frame and a foot's in the next are both refused: a jump is believed only when two refused
    fixes agree with each other, not merely because they come one after the other."""
    wm = WorldModel()
    wm.reset(robot_pose=(-0.6, 0.0, 0.0))
    ball = _seen_ball(wm)
    wm.update(ball_ego=(1.5, 0.8))  # a spurious blob far ahead ...
    wm.update(ball_ego=(0.9, -0.6))  # ... and a different one elsewhere in the next frame
    assert np.hypot(*(wm.ball - ball)) < 0.01 and wm.rejections == 2
    wm.update(ball_ego=(0.4, 0.0))  # the ball where it was: accepted, and the refused fixes are forgotten
    assert wm.rejections == 2 and wm.ball_age == 0
    wm.update(ball_ego=(0.9, -0.6))  # so a fix at the last refused one's place is a new candidate, refused
    assert np.hypot(*(wm.ball - ball)) < 0.01 and wm.rejections == 3
    wm.reset(robot_pose=(-0.6, 0.0, 0.0), ball_xy=tuple(ball))  # a new episode forgets the candidate too
    wm.update(ball_ego=(0.9, -0.6))
    assert np.hypot(*(wm.ball - ball)) < 0.01 and wm.rejections == 1


def test_a_kicked_ball_is_believed_when_two_refused_fixes_agree():
    rng = np.random.default_rng(6)
    wm = WorldModel()
    pose = np.array([-0.6, 0.0, 0.0])
    wm.reset(robot_pose=tuple(pose))
    _seen_ball(wm)
    kicked = np.array([0.3, 0.5])  # moved unseen, 0.9 m away
    wm.update(ball_ego=_ego(kicked, pose) + rng.normal(0, 0.02, 2))
    assert np.hypot(*(wm.ball - kicked)) > 0.5  # the first jump is refused ...
    wm.update(ball_ego=_ego(kicked, pose) + rng.normal(0, 0.02, 2))
    assert np.hypot(*(wm.ball - kicked)) < 0.1  # ... the second, at the same place, believed: within two frames
    # With a false blob between the two sightings, and a turn: the ball's field position is what must agree.
    wm.reset(robot_pose=tuple(pose))
    ball = _seen_ball(wm)
    wm.update(ball_ego=_ego(kicked, pose))
    wm.update(ball_ego=(1.5, -0.8))
    assert np.hypot(*(wm.ball - ball)) < 0.01  # neither fix moved the ball
    wm.update(odometry=TURN_LEFT)
    pose = _move(pose, TURN_LEFT, rng)
    wm.update(ball_ego=_ego(kicked, pose))
    assert np.hypot(*(wm.ball - kicked)) > 0.5  # the false blob replaced the kicked ball's fix as the candidate
    wm.update(ball_ego=_ego(kicked, pose))
    assert np.hypot(*(wm.ball - kicked)) < 0.05 and wm.rejections == 3


def test_a_refused_ball_fix_is_pushed_by_the_walk_like_the_ball():
    """The ball is believed far off, but lies at the toes; two forward walks push it 25 cm before it is seen again:
    the remembered fix was pushed with it, so the two agree."""
    rng = np.random.default_rng(7)
    wm = WorldModel()
    pose = np.array([-0.6, 0.0, 0.0])
    wm.reset(robot_pose=tuple(pose))
    _seen_ball(wm, ego=(1.0, 0.6))
    wm.update(ball_ego=(0.105, 0.0))  # at the toes: refused
    for _ in range(2):
        wm.update(odometry=WALK_FORWARD)
        pose = _move(pose, WALK_FORWARD, rng)
    wm.update(ball_ego=(0.105, 0.0))
    np.testing.assert_allclose(wm.ball_ego(), (0.105, 0.0), atol=0.03)
    assert wm.rejections == 1


def test_two_false_post_pairs_at_unrelated_places_do_not_relocalise():
    """A kidnap is believed when the refused pairs of posts agree with each other (the belief puts them at one place in
    the field, as it does a kidnapped robot's real posts, its odometry moving it as the robot moves); a false pair in
    one frame and a different one in the next re-initialise nothing."""
    wm = WorldModel()
    pose = (-0.6, 0.0, 0.0)
    wm.reset(robot_pose=pose)
    for left, right in (((1.5, 1.6), (1.9, 0.3)), ((2.4, -0.2), (2.0, -1.4))):
        wm.update(left_post_ego=left, right_post_ego=right)
    assert wm.kidnaps == 0 and wm.rejections == 2 and np.allclose(wm.pose, pose)
    # A kidnapped robot that walks and turns between two sightings of the real posts recovers at the second: the first
    # did not agree with the false pair before it, and replaced it.
    rng = np.random.default_rng(8)
    truth = np.array([0.8, -0.7, 0.4])
    for moves in ((WALK_FORWARD, TURN_LEFT), ()):
        left, right = (_ego(p, truth) + rng.normal(0, 0.02, 2) for p in wm.posts)
        wm.update(left_post_ego=left, right_post_ego=right)
        assert wm.kidnaps == (not moves)
        for a in moves:
            wm.update(odometry=a)
            truth = _move(truth, a, rng)
    assert np.hypot(*(wm.pose[:2] - truth[:2])) < 0.05 and abs(wm.pose[2] - truth[2]) < math.radians(3)


@pytest.mark.parametrize("start", ["known", "unknown"])
def test_two_posts_measured_at_one_place_are_refused_not_an_error(start):
    # A detector that labels one blob as both posts gives no fix (the posts stand a goal's width apart), whether the
    # heading is known or the pair would start the pose.
    wm = WorldModel()
    wm.reset(robot_pose=(-0.6, 0.0, 0.0) if start == "known" else None)
    pose, cov = wm.pose.copy(), wm.pose_cov.copy()
    wm.update(left_post_ego=(2.8, 0.1), right_post_ego=(2.8, 0.1))
    np.testing.assert_array_equal(wm.pose, pose)
    np.testing.assert_array_equal(wm.pose_cov, cov)
    assert wm.rejections == 1
    wm.update(own_left_post_ego=(-1.7, 0.2), own_right_post_ego=(-1.7, 0.2))
    assert wm.rejections == 2
