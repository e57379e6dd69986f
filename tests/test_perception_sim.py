"""CameraPerception on the real tasks: rendered head-camera frames against the simulation's ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

import tasks
from tasks.perception.camera import CameraConfigError
from tasks.perception.sim import CameraPerception
from tasks.state import INDEX, compute_state
from tests.conftest import SMALL

ANGLE_TOL = math.radians(3.0)
DIST_TOL = 0.10


def _ego(p, pose):
    d = np.asarray(p)[:2] - pose[:2]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def _close(est, gt) -> bool:
    da = abs((math.atan2(est[1], est[0]) - math.atan2(gt[1], gt[0]) + math.pi) % (2 * math.pi) - math.pi)
    return da <= ANGLE_TOL and abs(np.hypot(*est) - np.hypot(*gt)) <= DIST_TOL * np.hypot(*gt)


@pytest.fixture(scope="module")
def training():
    env = tasks.load("training", seed=3)
    env.reset()
    cp = CameraPerception(env.physics)
    yield env, cp
    cp.close()


def test_scoring_test_start_sees_ball_and_goal(training):
    env = tasks.load("scoring_test", seed=0, position=4)  # ball nearly straight ahead
    env.reset()
    ph = env.physics
    with CameraPerception(ph) as cp:
        meas = cp.measurements(ph)
        gt = ph.measurements()
        assert set(meas) == set(gt)
        pose = ph.robot_pose()
        for key, name in (("ball_xy", "ball"), ("left_post_xy", "left_post"), ("right_post_xy", "right_post")):
            st = getattr(cp.status, name)
            assert st.visible and st.age_s == 0 and st.confidence > 0.5, name
            assert _close(_ego(meas[key], pose), _ego(gt[key], pose)), (name, meas[key], gt[key])
        # The egocentric state variables are the camera's; the robot's own pose is exact.
        s_cam, s_gt = compute_state(**meas), compute_state(**gt)
        for var in ("robot_x", "robot_y", "robot_heading"):
            assert s_cam[INDEX[var]] == s_gt[INDEX[var]]
        assert abs(s_cam[INDEX["ball_angle"]] - s_gt[INDEX["ball_angle"]]) <= ANGLE_TOL
        assert abs(s_cam[INDEX["ball_dist"]] / s_gt[INDEX["ball_dist"]] - 1) <= DIST_TOL


def _in_frame(cp, points_ego) -> bool:
    """Whether egocentric points (n x 3) all project at least 15 px inside the head camera's frame."""
    uv = cp.camera.project_ego(np.asarray(points_ego, float))
    w, h = cp.camera.intrinsics.width, cp.camera.intrinsics.height
    return bool(np.all(np.isfinite(uv)) and np.all((15 < uv[:, 0]) & (uv[:, 0] < w - 15)
                                                   & (15 < uv[:, 1]) & (uv[:, 1] < h - 15)))


def test_random_views_detections_are_accurate(training):
    env, cp = training
    ph = env.physics
    views = 6 if SMALL else 12
    n_ball = n_posts = 0
    for _ in range(views):
        env.reset()
        cp.measurements(ph)
        pose = ph.robot_pose()
        ball = ph.ball_position()
        gt_ball = _ego(ball, pose)
        st = cp.status.ball
        if st.visible:
            assert _close(st.ego_xy, gt_ball), (st.ego_xy, gt_ball)
        # A ball well inside the frame and not too far must be seen (nothing on the field can hide it but the posts).
        if _in_frame(cp, [[gt_ball[0], gt_ball[1], cp.ball_radius]]) and np.hypot(*gt_ball) < 3.0:
            assert st.visible
            n_ball += 1
        left, right = ph.post_positions()
        for name, p in (("left_post", left), ("right_post", right)):
            t = getattr(cp.status, name)
            gt = _ego(p, pose)
            # A post whose foot and lower 30 cm are well inside the frame must be seen (and labelled) too.
            if _in_frame(cp, [[gt[0], gt[1], 0.0], [gt[0], gt[1], 0.3]]) and np.hypot(*gt) < 4.5:
                assert t.visible, (name, gt)
                n_posts += 1
            if t.visible:
                assert _close(t.ego_xy, gt), (name, t.ego_xy, gt)
    # The seeded views put the ball and the posts in frame often enough for the checks above to bite.
    assert n_ball >= views // 2 and n_posts >= views // 2, (n_ball, n_posts)


def test_a_frame_without_the_ball_holds_the_last_estimate(training):
    env, cp = training
    ph = env.physics
    env.reset()
    ph.place_robot(0.0, 0.0, 0.0)
    ph.place_ball(0.8, 0.1)
    ph.forward()
    first = cp.measurements(ph)
    assert cp.status.ball.visible
    seen_at = first["ball_xy"].copy()
    # The robot turns its back on the ball, and time passes.
    ph.place_robot(0.0, 0.0, math.pi)
    ph.forward()
    ph.data.time += 3.6
    later = cp.measurements(ph)
    st = cp.status.ball
    assert not st.visible and cp.last_ego.ball is None
    assert st.age_s == pytest.approx(3.6) and st.age_frames == 1
    assert later["ball_xy"] == pytest.approx(seen_at)  # held in the field frame
    # Egocentrically the held ball is now behind the robot, as it really is.
    ego = _ego(later["ball_xy"], ph.robot_pose())
    assert ego[0] < -0.5


def test_a_new_episode_forgets(training):
    env, cp = training
    ph = env.physics
    env.reset()
    ph.place_robot(0.0, 0.0, 0.0)
    ph.place_ball(0.8, 0.1)
    ph.forward()
    ph.data.time = 5.0
    cp.measurements(ph)
    assert cp.status.ball.ever_seen
    env.reset()  # time back to 0
    ph.place_robot(0.0, 0.0, math.pi)  # facing away from the ball and the goal
    ph.place_ball(0.8, 0.1)
    ph.forward()
    meas = cp.measurements(ph)
    st = cp.status
    assert not st.ball.ever_seen and st.ball.age_s == math.inf and st.ball.confidence == 0
    assert meas["ball_xy"] == pytest.approx(cp.ball_prior_xy)
    left, right = ph.post_positions()
    assert meas["left_post_xy"] == pytest.approx(left) and meas["right_post_xy"] == pytest.approx(right)


def test_after_a_macro_action(training):
    env, cp = training
    ph = env.physics
    env.reset()
    ph.place_robot(-0.5, 0.0, 0.0)
    ph.place_ball(0.4, 0.15)
    ph.forward()
    env.step(0)  # one walk, then the pause: the robot stands again
    cp.measurements(ph)
    pose = ph.robot_pose()
    st = cp.status.ball
    assert st.visible and _close(st.ego_xy, _ego(ph.ball_position(), pose))


def test_the_head_camera_sees_the_outer_scoring_positions():
    env = tasks.load("scoring_test", seed=0, position=0)  # ball 40.5 deg to the right
    env.reset()
    ph = env.physics
    gt = _ego(ph.ball_position(), ph.robot_pose())
    with CameraPerception(ph, fovy_deg=60.0) as narrow:
        narrow.measurements(ph)
        assert not narrow.status.ball.visible  # fovy 60 (fovx 75): out of view
    with CameraPerception(ph) as model_camera:  # the model's head_cam: fovy 75
        assert model_camera.camera.intrinsics.fovx_deg > 90
        model_camera.measurements(ph)
        assert model_camera.status.ball.visible and _close(model_camera.status.ball.ego_xy, gt)


def test_bad_configuration(training):
    env, _ = training
    with pytest.raises(CameraConfigError, match=r"camera 'eye' not found.*head_cam"):
        CameraPerception(env.physics, camera="eye")
    with pytest.raises(ValueError, match="attitude: expected one of"):
        CameraPerception(env.physics, attitude="guess")
    with pytest.raises(CameraConfigError, match="exceeds the model's offscreen buffer"):
        CameraPerception(env.physics, width=1280, height=960)
    other = tasks.load("training", seed=0)
    cp = CameraPerception(env.physics)
    try:
        with pytest.raises(ValueError, match="another model"):
            cp.render(other.physics)
    finally:
        cp.close()


@pytest.mark.slow
def test_statistics_over_random_views():
    env = tasks.load("training", seed=11)
    env.reset()
    ph = env.physics
    rng = np.random.default_rng(11)
    n = 40 if SMALL else 200
    errs: dict[str, list[tuple[float, float]]] = {"ball": [], "left_post": [], "right_post": []}
    with CameraPerception(ph) as cp:
        for k in range(n):
            env.reset()
            if k % 2:
                env.step(int(rng.integers(4)))
            cp.measurements(ph)
            pose = ph.robot_pose()
            left, right = ph.post_positions()
            for name, p in (("ball", ph.ball_position()), ("left_post", left), ("right_post", right)):
                t = getattr(cp.status, name)
                if t.visible:
                    gt = _ego(p, pose)
                    da = abs((math.atan2(t.ego_xy[1], t.ego_xy[0]) - math.atan2(gt[1], gt[0]) + math.pi)
                             % (2 * math.pi) - math.pi)
                    errs[name].append((math.degrees(da), abs(np.hypot(*t.ego_xy) / np.hypot(*gt) - 1)))
    for name, e in errs.items():
        assert len(e) >= 3, name
        a = np.array(e)
        assert np.median(a[:, 0]) <= 3.0 and np.median(a[:, 1]) <= 0.10, (name, np.median(a, axis=0))
        assert np.mean((a[:, 0] <= 10) & (a[:, 1] <= 0.3)) >= 0.9, name  # precision


def test_the_field_lines_seen_lie_on_the_map():
    """The white points of rendered frames, projected at the true pose, lie on the markings (a 5 cm line: within
    its half-width and a little for the pixel grid)."""
    from tasks.perception.lines import FieldLines

    env = tasks.load("training", seed=3)
    env.reset()
    cp = CameraPerception(env.physics)
    lines = FieldLines()
    n_seen = 0
    for action in (None, 3, 3, 0, 2):
        if action is not None:
            env.step(action)
        ego = cp.ego_measurements(env.physics)
        pts = ego.line_points
        assert pts is not None
        r, _, idx = lines.residuals(env.physics.robot_pose(), pts, gate=1.0)
        assert len(idx) == len(pts) and (len(r) == 0 or np.abs(r).max() < 0.04)
        n_seen += len(pts)
    cp.close()
    assert n_seen >= 40


def test_the_camera_renders_without_multisampling_and_leaves_the_model_as_it_was(training, monkeypatch):
    from tasks import gl

    env, _ = training
    model = env.physics.model
    samples = model.vis.quality.offsamples
    assert samples > 0  # the model asks for multisampling, so turning it off is visible
    made_with = []  # the model's offsamples when each GL context is made (MuJoCo reads it then)
    real = gl.renderer

    def recording(m, *args, **kwargs):
        made_with.append(m.vis.quality.offsamples)
        return real(m, *args, **kwargs)

    monkeypatch.setattr(gl, "renderer", recording)
    with CameraPerception(env.physics):
        assert model.vis.quality.offsamples == samples
    with CameraPerception(env.physics, multisample=True):
        assert model.vis.quality.offsamples == samples
    assert made_with == [0, samples]


def test_the_own_goals_blue_posts_are_detected_and_labelled(training):
    """Facing the own goal, the same post detector finds its blue posts (the yellow ones are behind the robot), labelled
    left and right as an attacker facing that goal sees them, with the belief's prior and without one."""
    env, cp = training
    ph = env.physics
    own_left, own_right = ph.post_positions("own_goal")
    for x, y, heading in ((-1.0, 0.2, math.pi), (-0.6, -0.5, math.radians(160)), (-1.5, 0.6, math.radians(-150))):
        ph.place_robot(x, y, heading)
        ph.forward()
        pose = ph.robot_pose()
        for prior in (None, np.array([x, y, np.nan])):  # the true pose, then no heading (labels from the field side)
            ego = cp.ego_measurements(ph, prior_pose=prior)
            assert ego.left_post is None and ego.right_post is None
            for name, truth in (("own_left_post", own_left), ("own_right_post", own_right)):
                got = getattr(ego, name)
                assert got is not None, (x, y, heading, name, prior)
                assert _close(np.array(got.xy), _ego(truth, pose)), (x, y, heading, name, got.xy)


def test_a_post_whose_top_is_in_view_stands_as_high_as_the_goal(training):
    """`PostBlob.top_height` is metric: a detected post whose top is in the frame (a far one: the head camera looks
    down) stands the goal's height above the carpet (the posts with the crossbar, 0.9 m), in random training views.
    The blob can hold both posts under the crossbar, whose top is then the nearer post's: a farther post's height reads
    higher, never lower, and the check that drops short blobs needs only that."""
    env, cp = training
    heights = []
    for seed in range(80):
        env.task.random.seed(seed)
        env.reset()
        ph = env.physics
        cp.ego_measurements(ph)
        det, pose, attitude = cp.last_detections, ph.robot_pose(), cp.attitude_of(ph)
        true = [_ego(p, pose) for goal in ("opponent_goal", "own_goal") for p in ph.post_positions(goal)]
        # Not at the wide lens's sides: there a post leans even in the level view, and a sliver of it reads short.
        feet = [(cp.camera.ground_points(np.array([b.u, b.v_bottom]), 0.0, **attitude), b.top_height)
                for b in det.posts + det.own_posts if 0.1 * det.width < b.u < 0.9 * det.width]
        for t in true:  # a real post's tallest blob (beside it there can be slivers of its edge)
            at_post = [h if math.isfinite(h) else math.inf for foot, h in feet if np.hypot(*(foot - t)) < 0.3]
            if at_post and math.isfinite(max(at_post)):  # its top in view
                heights.append(max(at_post))
    assert len(heights) >= 10
    assert min(heights) >= 0.85 * cp.field.goal_height
    assert np.median(heights) == pytest.approx(cp.field.goal_height, rel=0.1)


def test_closing_an_env_releases_its_head_camera():
    """close() had left each camera env's renderer and GL context (about 25 MB) held, through gymnasium and dm_control
    alike; an episode after close() makes them again, and plays as before."""
    from tasks.gym_env import SoccerEnv

    env = SoccerEnv("scoring_test", perception="camera")
    first, _ = env.reset(seed=0)
    cam = env.task.camera
    env.close()
    assert env.task.camera is None and cam._renderer is None
    again, _ = env.reset(seed=0)
    np.testing.assert_array_equal(first, again)
    env.close()
    env.close()  # twice, as gymnasium allows
    dm = tasks.load("scoring_test", perception="camera")
    dm.reset()
    cam = dm.task.camera
    dm.close()
    assert dm.task.camera is None and cam._renderer is None


def test_a_frame_of_another_size_than_the_camera_models_is_refused():
    """A 640 x 480 frame read through the 320 x 240 model had put the ball 0.6 m off and lost a post, without a
    word; a transposed one was accepted too."""
    import cv2

    from tasks.perception.detect import FrameError
    from tasks.perception.lines import line_points

    env = tasks.load("scoring_test", seed=0, position=4)
    env.reset()
    ph = env.physics
    with CameraPerception(ph) as cp:
        img = cp.render(ph)
        h, w = img.shape[:2]
        for bad in (cv2.resize(img, (2 * w, 2 * h)), np.ascontiguousarray(img.transpose(1, 0, 2))):
            with pytest.raises(FrameError, match=rf"{bad.shape[1]} x {bad.shape[0]} pixels, but the camera model is "
                                                 rf"{w} x {h}"):
                cp.ego_measurements(ph, image=bad)
            with pytest.raises(FrameError, match="line_points: the frame"):
                line_points(bad, cp.camera)
        assert cp.ego_measurements(ph, image=img).ball is not None  # the frame of the model's size still measures
