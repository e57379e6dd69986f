"""The real-camera path: checkerboard calibration on drawn boards, CameraSource on frames from cv2.VideoCapture."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

import tasks
from tasks.hardware.errors import PerceptionError
from tasks.hardware.perception import Measurement, PerceptionSource
from tasks.perception.camera import CameraConfigError, Intrinsics
from tasks.perception.posts import pose_from_posts
from tasks.perception.real import CameraSource, calibrate, load_calibration, main
from tasks.perception.sim import CameraPerception

K_TRUE = np.array([[520.0, 0.0, 322.0], [0.0, 515.0, 236.0], [0.0, 0.0, 1.0]])
BOARD, SQUARE, PX = (9, 6), 0.025, 40  # inner corners, metres and texture pixels per square


def _rot(rx: float, ry: float, rz: float) -> np.ndarray:
    r, _ = cv2.Rodrigues(np.array([rx, ry, rz]))
    return r


def _board_views(folder, n: int = 8, seed: int = 0, size=(640, 480)) -> None:
    """Pinhole photos of a flat checkerboard (with its white margin) from random poses, through K_TRUE."""
    cols, rows = BOARD[0] + 1, BOARD[1] + 1
    tex = np.full(((rows + 2) * PX, (cols + 2) * PX), 255, np.uint8)
    for i in range(rows):
        for j in range(cols):
            if (i + j) % 2 == 0:
                tex[(i + 1) * PX:(i + 2) * PX, (j + 1) * PX:(j + 2) * PX] = 0
    s = SQUARE / PX
    tex_to_board = np.array([[s, 0, -PX * s], [0, s, -PX * s], [0, 0, 1]])
    centre = np.array([cols * SQUARE / 2, rows * SQUARE / 2, 0.0])
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        r = _rot(*rng.uniform(-0.45, 0.45, 2), rng.uniform(-0.2, 0.2))
        t = -r @ centre + np.array([rng.uniform(-0.04, 0.04), rng.uniform(-0.03, 0.03), rng.uniform(0.45, 0.6)])
        h = K_TRUE @ np.column_stack([r[:, 0], r[:, 1], t]) @ tex_to_board
        img = cv2.warpPerspective(tex, h, size, flags=cv2.INTER_LINEAR, borderValue=128)
        cv2.imwrite(str(folder / f"board_{k:02d}.png"), img)


def test_a_fit_the_loader_would_refuse_is_not_written(tmp_path, capsys):
    """Views that no pinhole camera gives (each a homography of its own, jittered corners) fit a lens model that folds
    the image: refused in one line, as `load_calibration` would refuse the file, and nothing written."""
    board = np.full((9 * 60, 12 * 60), 255, np.uint8)
    for r in range(7):
        for c in range(10):
            if (r + c) % 2 == 0:
                board[(r + 1) * 60:(r + 2) * 60, (c + 1) * 60:(c + 2) * 60] = 0
    h, w = board.shape
    rng = np.random.default_rng(0)
    (tmp_path / "boards").mkdir()
    for k in range(8):
        dst = np.float32([[100, 80], [1180, 80], [1180, 880], [100, 880]]) + rng.uniform(-80, 80, (4, 2)).astype(np.float32)
        m = cv2.getPerspectiveTransform(np.float32([[0, 0], [w, 0], [w, h], [0, h]]), dst)
        cv2.imwrite(str(tmp_path / "boards" / f"img{k}.png"), cv2.warpPerspective(board, m, (1280, 960), borderValue=128))
    out = tmp_path / "head_cam.json"
    assert main(["calibrate", "--images", str(tmp_path / "boards"), "--out", str(out), "--board", "9x6"]) == 2
    err = capsys.readouterr().err
    assert "calibration from 8 images" in err and "not monotonic" in err and "some in the frame's corners" in err, err
    assert err.count("\n") == 1 and not out.exists()


def test_calibration_recovers_the_intrinsics(tmp_path, capsys):
    _board_views(tmp_path / "boards")
    out = tmp_path / "calib.json"
    rc = main(["calibrate", "--images", str(tmp_path / "boards"), "--out", str(out), "--board", "9x6",
               "--square", str(SQUARE)])
    assert rc == 0 and "wrote" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["image_size"] == [640, 480] and len(data["images_used"]) == 8
    assert data["rms_px"] < 0.5
    intr, ex, det = load_calibration(out)
    assert intr.fx == pytest.approx(520.0, rel=0.02) and intr.fy == pytest.approx(515.0, rel=0.02)
    assert intr.cx == pytest.approx(322.0, abs=6) and intr.cy == pytest.approx(236.0, abs=6)
    assert ex is None and det is None


def test_calibration_errors(tmp_path):
    with pytest.raises(CameraConfigError, match="folder not found"):
        calibrate(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(CameraConfigError, match="no image files"):
        calibrate(tmp_path / "empty")
    blank = tmp_path / "blank"
    blank.mkdir()
    for k in range(3):
        cv2.imwrite(str(blank / f"b{k}.png"), np.full((120, 160), 200, np.uint8))
    for square in (math.inf, 1e300, 0.0, math.nan):  # inf and 1e300 had reached OpenCV's solver: a traceback, exit 1
        with pytest.raises(CameraConfigError, match=r"square size must be in \(0, 1\] m"):
            calibrate(blank, square_m=square)
    with pytest.raises(CameraConfigError, match=r"found in 0 of 3 images.*check --board"):
        calibrate(blank, min_images=2)
    with pytest.raises(CameraConfigError, match=r"found in 0 of 3 images"):  # OpenCV needs one view, whatever is asked
        calibrate(blank, min_images=0)
    cv2.imwrite(str(blank / "b9.png"), np.full((100, 160), 200, np.uint8))
    with pytest.raises(CameraConfigError, match="b9.png is 160x100"):
        calibrate(blank)
    (blank / "b9.png").unlink()
    (blank / "c.png").write_bytes(b"not a png")
    with pytest.raises(CameraConfigError, match="cannot read .*c.png"):
        calibrate(blank)


def test_bad_calibration_file(tmp_path):
    p = tmp_path / "calib.json"
    k = [[260.0, 0.0, 159.5], [0.0, 260.0, 119.5], [0.0, 0.0, 1.0]]
    p.write_text(json.dumps({"image_size": [320, 240], "camera_matrix": k, "fx": 3}))
    with pytest.raises(CameraConfigError, match=r"calib.json: unknown field\(s\) \['fx'\]"):
        load_calibration(p)
    p.write_text(json.dumps({"image_size": [320, 240], "camera_matrix": k, "extrinsics": {"pitch_down_deg": 30}}))
    with pytest.raises(CameraConfigError, match=r"extrinsics: missing field\(s\)"):
        load_calibration(p)
    with pytest.raises(CameraConfigError, match="calibration file not found"):
        CameraSource(0, tmp_path / "nope.json")
    # a lens whose image radius turns back inside the image (a strong negative k1) would fold two rays onto one pixel
    p.write_text(json.dumps({"image_size": [320, 240], "camera_matrix": k, "dist_coeffs": [-0.9, 0.0, 0.0, 0.0]}))
    with pytest.raises(CameraConfigError, match=r"calib.json: distortion .* is not monotonic"):
        load_calibration(p)
    p.write_text(json.dumps({"image_size": [320, 240], "camera_matrix": k, "dist_coeffs": [-0.3, 0.1, 0.0, 0.0]}))
    assert load_calibration(p)[0].dist == (-0.3, 0.1, 0.0, 0.0)  # a webcam's barrel distortion is fine


def _write_sim_frames(folder, n_frames: int = 2):
    """Head-camera frames of the scoring test's start (as a camera would write them, BGR), and the truth."""
    env = tasks.load("scoring_test", seed=0, position=5)
    env.reset()
    ph = env.physics
    folder.mkdir()
    with CameraPerception(ph) as cp:
        img = cp.render(ph)
        camera = cp.camera
    for k in range(n_frames):
        cv2.imwrite(str(folder / f"frame_{k:03d}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    return ph, camera


def _ego(p, pose):
    d = np.asarray(p)[:2] - pose[:2]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def test_camera_source_measures_from_a_video_capture(tmp_path):
    ph, camera = _write_sim_frames(tmp_path / "frames")
    calib = tmp_path / "calib.json"
    # A calibration made at twice the resolution: the source scales it to the frames' 320 x 240.
    calib.write_text(json.dumps(camera.intrinsics.scaled(640, 480).to_dict()
                                | {"extrinsics": camera.extrinsics.to_dict()}))
    src = CameraSource(str(tmp_path / "frames" / "frame_%03d.png"), calib)
    try:
        assert isinstance(src, PerceptionSource)
        src.reset("scoring_test", 0)
        m = src.measure()
        assert isinstance(m, Measurement)
        pose = ph.robot_pose()
        left, right = ph.post_positions()
        for got, want in ((m.ball_ego, ph.ball_position()), (m.left_post_ego, left), (m.right_post_ego, right)):
            assert got is not None
            gt = _ego(want, pose)
            assert math.degrees(abs(math.atan2(got[1], got[0]) - math.atan2(gt[1], gt[0]))) < 3
            assert abs(np.hypot(*got) / np.hypot(*gt) - 1) < 0.10
        # The robot environment's pose from the two posts: the camera alone places the robot.
        x, y, h = pose_from_posts(np.array(m.left_post_ego), np.array(m.right_post_ego), tasks.field.FieldParams())
        assert (x, y) == pytest.approx(tuple(pose[:2]), abs=0.1) and h == pytest.approx(pose[2], abs=math.radians(3))
        src.measure()
        with pytest.raises(PerceptionError, match="no frame after 3 attempt"):
            src.measure()  # the two frames are used up: like a camera that stopped delivering
    finally:
        src.close()


def test_camera_source_errors(tmp_path):
    intr = Intrinsics.from_fovy(320, 240, 60.0)
    with pytest.raises(PerceptionError, match="cannot be opened"):
        CameraSource(str(tmp_path / "none_%03d.png"), intr)
    _write_sim_frames(tmp_path / "frames", 1)
    src = CameraSource(str(tmp_path / "frames" / "frame_%03d.png"), Intrinsics.from_fovy(320, 320, 60.0))
    try:
        with pytest.raises(CameraConfigError, match="aspect ratio differs"):
            src.measure()
    finally:
        src.close()
    with pytest.raises(PerceptionError, match="closed"):
        src.read()
    with pytest.raises(ValueError, match="flush: expected an integer"):
        CameraSource(0, intr, flush=-1)


def test_a_stalled_stream_is_found_in_seconds_not_half_a_minute():
    """A loopback MJPEG server sends 30 frames and then keeps the connection open without sending more (a camera
    that hangs): the head camera's source opens streams with the tracker's 5 s time-outs (OpenCV's default is 30 s)."""
    import socket
    import threading
    import time

    ok, jpg = cv2.imencode(".jpg", np.full((240, 320, 3), 60, np.uint8))
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    done = threading.Event()

    def serve():
        conn, _ = server.accept()
        conn.recv(4096)
        conn.sendall(b"HTTP/1.0 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=frame\r\n\r\n")
        for _ in range(30):
            conn.sendall(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(jpg)
                         + jpg.tobytes() + b"\r\n")
            time.sleep(0.03)
        done.wait(60)
        conn.close()

    threading.Thread(target=serve, daemon=True).start()
    t0 = time.monotonic()
    src = CameraSource(f"http://127.0.0.1:{server.getsockname()[1]}/stream.mjpg", Intrinsics.from_fovy(320, 240, 60.0))
    try:
        with pytest.raises(PerceptionError, match="the stream stopped"):
            for _ in range(200):
                src.measure()
        assert time.monotonic() - t0 < 20.0
    finally:
        done.set()
        src.close()
        server.close()


def test_camera_source_delivers_the_simulated_cameras_line_points(tmp_path):
    """The same white-marking detection as the simulated camera (tasks/perception/lines.py), through the calibration's
    intrinsics, distortion and the model's mounting: the same ground points from the same frame, on the markings."""
    from tasks.perception.lines import FieldLines, line_points

    ph, camera = _write_sim_frames(tmp_path / "frames", 1)
    calib = tmp_path / "calib.json"
    calib.write_text(json.dumps(camera.intrinsics.to_dict()))  # the lens's distortion included; mounting: the model's
    src = CameraSource(str(tmp_path / "frames" / "frame_%03d.png"), calib)
    try:
        m = src.measure()
    finally:
        src.close()
    frame = cv2.cvtColor(cv2.imread(str(tmp_path / "frames" / "frame_000.png")), cv2.COLOR_BGR2RGB)
    want = line_points(frame, camera)
    assert len(want) >= 10 and m.line_points_ego is not None
    np.testing.assert_allclose(np.array(m.line_points_ego), want, atol=1e-9)
    resid, _, idx = FieldLines(tasks.field.FieldParams()).residuals(ph.robot_pose(), want, gate=0.25)
    assert len(idx) == len(want) and np.abs(resid).max() < 0.03  # at the true pose, within a line's width
    # Switched off, the source measures no line points (the world model then localises from the posts alone).
    src = CameraSource(str(tmp_path / "frames" / "frame_%03d.png"), calib, lines=None)
    try:
        assert src.measure().line_points_ego is None
    finally:
        src.close()


def test_camera_source_measures_the_own_goals_posts(tmp_path):
    """Facing the own (blue) goal, the real-camera path finds its posts with the same detector, and they place the
    robot (`pose_from_posts` on the own goal's map posts)."""
    env = tasks.load("training", seed=0)
    env.reset()
    ph = env.physics
    ph.place_robot(-1.0, 0.3, math.radians(170))
    ph.forward()
    (tmp_path / "frames").mkdir()
    with CameraPerception(ph) as cp:
        cv2.imwrite(str(tmp_path / "frames" / "frame_000.png"), cv2.cvtColor(cp.render(ph), cv2.COLOR_RGB2BGR))
        intr = cp.camera.intrinsics
    src = CameraSource(str(tmp_path / "frames" / "frame_%03d.png"), intr)
    try:
        m = src.measure()
    finally:
        src.close()
    assert m.left_post_ego is None and m.right_post_ego is None
    assert m.own_left_post_ego is not None and m.own_right_post_ego is not None
    x, y, h = pose_from_posts(np.array(m.own_left_post_ego), np.array(m.own_right_post_ego), tasks.field.FieldParams(),
                              "own_goal")
    pose = ph.robot_pose()
    assert (x, y) == pytest.approx(tuple(pose[:2]), abs=0.1)
    assert abs(math.remainder(h - pose[2], 2 * math.pi)) < math.radians(3)


def test_camera_source_labels_a_single_post_with_the_world_models_prior(tmp_path):
    """Without a pose a single post cannot be told left from right (it is left out); with the robot environment's
    predicted pose (`set_prior`, as the simulated camera uses its belief) it is labelled and measured."""
    env = tasks.load("training", seed=0)
    env.reset()
    ph = env.physics
    ph.place_robot(1.0, -0.2, math.radians(-45))  # the right post in view, the left one out of it
    ph.forward()
    (tmp_path / "frames").mkdir()
    with CameraPerception(ph) as cp:
        img = cv2.cvtColor(cp.render(ph), cv2.COLOR_RGB2BGR)
        intr = cp.camera.intrinsics
    for k in range(2):
        cv2.imwrite(str(tmp_path / "frames" / f"frame_{k:03d}.png"), img)
    src = CameraSource(str(tmp_path / "frames" / "frame_%03d.png"), intr)
    try:
        blind = src.measure()
        assert blind.left_post_ego is None and blind.right_post_ego is None and src.last_ego.unlabelled_posts == 1
        src.set_prior((1.05, -0.17, math.radians(-42)))  # a prediction a few cm and degrees off
        m = src.measure()
    finally:
        src.close()
    pose = ph.robot_pose()
    truth = _ego(ph.post_positions()[1], pose)
    assert m.left_post_ego is None and m.right_post_ego is not None
    assert abs(np.hypot(*m.right_post_ego) / np.hypot(*truth) - 1) < 0.05
    assert math.degrees(abs(math.atan2(m.right_post_ego[1], m.right_post_ego[0]) - math.atan2(truth[1], truth[0]))) < 2
