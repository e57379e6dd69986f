"""The overhead tracker on synthetic frames: calibration, pose, ball, falls, goals and outs, bad input."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from tasks.hardware import markers
from tasks.hardware.errors import ConfigError, DeviceLostError, PerceptionError, exit_status
from tasks.hardware.executor import ActionExecutor
from tasks.hardware.robot_env import RobotEnv
from tasks.hardware.tracker import (
    OverheadTracker,
    calibrate_from_corners,
    calibrate_from_markers,
    load_field_calibration,
    open_tracker,
    parse_tracker_spec,
    write_field_calibration,
)
from tasks.hardware.transmitters import DryTransmitter
from tests.hw_frames import CAMERA_XYZ, FIELD, FrameList, draw, floor_to_image, to_image


@pytest.fixture(scope="module")
def calib():
    return calibrate_from_markers(draw(), FIELD, camera="synthetic", camera_xyz=CAMERA_XYZ)


def _tracker(images, calib, **kw):
    return OverheadTracker(FrameList(images), calib, live=False, **kw)


# -- calibration -------------------------------------------------------------------------------------------------------
def test_marker_calibration_maps_the_floor(calib):
    assert calib.image_size == (1280, 960) and calib.points == 4 and calib.rms_m < 1e-3
    pts = np.array([(0.0, 0.0), (2.0, 1.0), (-1.5, -0.7)])
    assert np.allclose(calib.to_field(floor_to_image(pts)), pts, atol=0.005)


def test_clicked_corners_give_the_same_homography(calib):
    hl, hw = FIELD.half_length, FIELD.half_width
    clicked = floor_to_image([(-hl, hw), (hl, hw), (hl, -hw), (-hl, -hw)]) + np.array([0.4, -0.3])  # a hand's error
    by_hand = calibrate_from_corners(clicked.tolist(), (1280, 960), FIELD)
    pts = floor_to_image([(1.0, 0.5), (-2.0, 1.2)])
    assert np.allclose(by_hand.to_field(pts), calib.to_field(pts), atol=0.01)


def test_calibration_needs_all_four_corner_markers():
    img = draw()
    img[:, :200] = (40, 120, 40)  # the left corners out of view
    with pytest.raises(PerceptionError, match=r"corner marker\(s\) \[1, 4\] not seen"):
        calibrate_from_markers(img, FIELD)


@pytest.mark.parametrize("swapped", [(1, 2), (2, 3), (1, 3)])  # neighbours, and corners across the field
def test_corner_markers_taped_at_each_other_s_corners_are_refused(swapped):
    """A homography through four points fits any four exactly (residual 0): the order is checked by itself."""
    img, where = draw(), markers.corner_positions(FIELD)
    a, b = swapped
    for i, at in ((a, where[b]), (b, where[a])):
        markers.paste_marker(img, i, to_image(markers.square_corners(at, 0.0, 0.2)))
    with pytest.raises(PerceptionError, match="the corner markers do not go round the field in order"):
        calibrate_from_markers(img, FIELD)


def test_calibration_file_round_trip_is_atomic(tmp_path, calib):
    path = write_field_calibration(tmp_path / "field.json", calib)
    assert [p.name for p in tmp_path.iterdir()] == ["field.json"]  # no temporary file left behind
    back = load_field_calibration(path)
    assert back.image_size == calib.image_size and back.camera_xyz == CAMERA_XYZ
    assert np.allclose(back.homography, calib.homography)


@pytest.mark.parametrize("edit, field", [
    (lambda d: d.update(schema="robosapien-calibration/1"), "schema"),
    (lambda d: d.update(image_size=[640]), "image_size"),
    (lambda d: d.update(homography=[[1, 0], [0, 1]]), "homography"),
    (lambda d: d.update(camera_xyz=[0, 0, -1]), "camera_xyz"),
    (lambda d: d.update(camera_xyz=[0, float("nan"), 3]), "camera_xyz: expected X,Y,Z in metres, three finite"),
    (lambda d: d.update(camera_xyz=[0, 0, float("inf")]), "camera_xyz: expected X,Y,Z in metres, three finite"),
    (lambda d: d.update(camera_xyz=[0, True, 3]), "camera_xyz: expected X,Y,Z in metres, three finite"),
    (lambda d: d.update(camera_xyz=[0, 0, 250]), "camera_xyz: .*centimetres typed"),
    (lambda d: d.update(image_size=[True, 960]), "image_size"),
    (lambda d: d.update(rms_m=float("nan")), "rms_m"),
    (lambda d: d.update(rms_m=True), "rms_m"),
    (lambda d: d.update(colour="red"), "unknown field"),
])
def test_bad_calibration_files_name_the_field(tmp_path, calib, edit, field):
    data = calib.to_json()
    edit(data)
    path = tmp_path / "field.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=field) as info:
        load_field_calibration(path)
    assert exit_status(info.value) == 2 and str(path) in str(info.value)


@pytest.mark.parametrize("height", [0.3, 0.36, 0.6])
def test_a_camera_not_well_above_the_head_marker_is_refused_by_name(tmp_path, calib, height):
    """At or below the marker the parallax correction mirrors the pose through the camera's nadir (a robot at
    (-0.6, 0) facing the goal read as (+0.45, 0) facing away); just above, it shrinks every pose towards it."""
    path = write_field_calibration(tmp_path / "field.json", replace(calib, camera_xyz=(0.0, 0.0, height)))
    with pytest.raises(ConfigError, match=rf"--tracker: field calibration {path}: camera_xyz: the camera at "
                                          rf"{height:g} m is not 0.5 m above the head marker at 0.36 m") as info:
        open_tracker(f"overhead:57?calib={path}")  # refused before camera 57 (not there) is opened
    assert exit_status(info.value) == 2
    with pytest.raises(ConfigError, match="marker at 0.2 m"):  # the marker height in use decides
        open_tracker(f"overhead:57?calib={path}&marker_height=0.2")
    assert OverheadTracker(None, replace(calib, camera_xyz=(0.0, 0.0, 2.0)), live=False, marker_height_m=0.9)


def test_missing_calibration_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_field_calibration(tmp_path / "nope.json")


def test_calibration_for_another_camera_is_refused(calib):
    small = cv2.resize(draw((0.0, 0.0, 0.0), (0.5, 0.0)), (640, 480))
    with pytest.raises(ConfigError, match="is for a 1280x960 camera, but .* gives 640x480 frames"):
        _tracker([small] * 2, calib).measure()


# -- pose and ball -----------------------------------------------------------------------------------------------------
def test_pose_and_ball_with_parallax_and_noise(calib):
    rng = np.random.default_rng(0)
    worst_xy, worst_h, worst_ball = 0.0, 0.0, 0.0
    for _ in range(12):
        pose = (rng.uniform(-2.0, 2.0), rng.uniform(-1.3, 1.3), rng.uniform(-math.pi, math.pi))
        ball = (rng.uniform(-2.0, 2.0), rng.uniform(-1.3, 1.3))
        m = _tracker([draw(pose, ball, rng=rng)] * 2, calib).measure()
        worst_xy = max(worst_xy, math.dist(m.robot_pose[:2], pose[:2]))
        worst_h = max(worst_h, abs(math.remainder(m.robot_pose[2] - pose[2], math.tau)))
        worst_ball = max(worst_ball, math.dist(m.ball_xy, ball))
        assert m.fallen is False and m.outcome == "none"
    assert worst_xy < 0.02 and math.degrees(worst_h) < 3.0 and worst_ball < 0.02, (worst_xy, worst_h, worst_ball)


def test_without_the_camera_position_the_head_is_seen_displaced(calib):
    pose = (2.0, 1.2, 0.0)
    with_xyz = _tracker([draw(pose)] * 2, calib).measure().robot_pose
    without = _tracker([draw(pose)] * 2, replace(calib, camera_xyz=None)).measure().robot_pose
    assert math.dist(with_xyz[:2], pose[:2]) < 0.01
    # 0.36 m of head height under a camera 4 m up: the marker lands about 9 % further out.
    assert math.dist(without[:2], pose[:2]) == pytest.approx(math.hypot(2.0, 1.2) * 0.36 / 3.64, rel=0.1)


@pytest.mark.parametrize("ball, outcome", [
    ((FIELD.half_length + 0.1, 0.2), "success"),
    ((FIELD.half_length + 0.1, 1.0), "failure"),
    ((0.5, FIELD.half_width + 0.1), "failure"),
    ((1.0, 0.3), "none"),
    (None, None),
])
def test_goals_and_outs_follow_the_rules(calib, ball, outcome):
    m = _tracker([draw((0.0, 0.0, 0.0), ball)] * 2, calib).measure()
    assert m.outcome == outcome and (m.ball_xy is None) == (ball is None)


# -- falls and lost markers --------------------------------------------------------------------------------------------
def test_fall_is_debounced(calib):
    up, tilted = draw((0.3, 0.2, 1.0), (1.0, 0.0)), draw((0.3, 0.2, 1.0), (1.0, 0.0), tilt_deg=70)
    tracker = _tracker([up, tilted, tilted, up, tilted, tilted, tilted], calib, frames=1, fall_frames=3)
    assert [tracker.measure().fallen for _ in range(7)] == [False, False, False, False, False, False, True]


def test_a_tilt_below_the_threshold_is_no_fall(calib):
    leaning = draw((0.3, 0.2, 1.0), (1.0, 0.0), tilt_deg=30)
    m = _tracker([leaning] * 6, calib, frames=3, fall_frames=3).measure()
    assert m.fallen is False and m.robot_pose is not None


def test_marker_lost_in_the_field_is_a_fall(calib):
    up, gone = draw((0.3, 0.2, 1.0), (1.0, 0.0)), draw(None, (1.0, 0.0))
    tracker = _tracker([up, up, gone, gone, gone, gone], calib, frames=2, fall_frames=3)
    assert tracker.measure().fallen is False
    assert tracker.measure().fallen is False  # two lost frames: not yet
    m = tracker.measure()
    assert m.fallen is True and m.outcome == "fall"


def test_marker_lost_at_the_edge_is_lost_perception(calib):
    edge = draw((-2.26, 0.0, math.pi), None)  # the marker (6 cm behind: at -2.2 m) is within 25 px of the left edge
    gone = draw(None, None)
    tracker = _tracker([edge, edge, gone, gone], calib)
    tracker.measure()
    with pytest.raises(PerceptionError, match="edge of .* view") as info:
        tracker.measure()
    assert exit_status(info.value) == 3


def test_marker_never_seen(calib):
    with pytest.raises(PerceptionError, match="not in .* view"):
        _tracker([draw(None, (0.5, 0.0))] * 2, calib).measure()


def test_stream_that_stops(calib):
    tracker = _tracker([draw((0.0, 0.0, 0.0))] * 2, calib)
    tracker.measure()
    with pytest.raises(DeviceLostError, match="stream stopped"):
        tracker.measure()


# -- sources and specs -------------------------------------------------------------------------------------------------
def test_spec_parsing():
    assert parse_tracker_spec("overhead:0?calib=f.json") == ("0", {"calib": "f.json"})
    assert parse_tracker_spec("overhead:http://h:8080/o.mjpg?res=hi?calib=f.json&marker=3") == \
        ("http://h:8080/o.mjpg?res=hi", {"calib": "f.json", "marker": 3})
    for bad, what in (("camera:0", "overhead:SOURCE"), ("overhead:0", "calib=FILE"), ("overhead:?calib=x", "source"),
                      ("overhead:0?calib=x&marker=one", "marker")):
        with pytest.raises(ConfigError, match=what):
            parse_tracker_spec(bad)


@pytest.mark.parametrize("marker", [60, -1, 2])  # outside the dictionary (never seen), and a corner's id
def test_a_robot_marker_id_that_cannot_be_the_robot_s_is_refused_before_the_camera_opens(tmp_path, calib, marker):
    cal = tmp_path / "field.json"
    write_field_calibration(cal, calib)
    with pytest.raises(ConfigError, match=rf"--tracker: marker: expected an id in 0-49 other than the corners' 1, 2, "
                                          rf"3, 4, got {marker}"):
        open_tracker(f"overhead:{tmp_path}/nothing.avi?calib={cal}&marker={marker}")  # no such file: not opened


def test_a_video_file_through_videocapture(tmp_path, calib):
    video = str(tmp_path / "overhead.avi")
    out = cv2.VideoWriter(video, cv2.VideoWriter_fourcc(*"MJPG"), 10, (1280, 960))
    assert out.isOpened()
    for _ in range(2):
        out.write(draw((1.0, -0.5, 2.0), (FIELD.half_length + 0.1, 0.0)))
    out.release()
    cal = write_field_calibration(tmp_path / "field.json", calib)
    tracker = open_tracker(f"overhead:{video}?calib={cal}")
    m = tracker.measure()
    assert math.dist(m.robot_pose[:2], (1.0, -0.5)) < 0.03 and m.outcome == "success"
    with pytest.raises(DeviceLostError, match="stream stopped"):
        tracker.measure()
    tracker.close()


def test_missing_camera(tmp_path):
    cal = tmp_path / "field.json"
    write_field_calibration(cal, calibrate_from_markers(draw(), FIELD))
    # A video file that is not there is a path mistyped (2), as a missing snapshot is; a camera not there is a fault.
    with pytest.raises(ConfigError, match="nothing.avi': no such file") as info:
        open_tracker(f"overhead:{tmp_path}/nothing.avi?calib={cal}")
    assert exit_status(info.value) == 2
    with pytest.raises(DeviceLostError, match="camera '/dev/video57': cannot be opened") as info:
        open_tracker(f"overhead:/dev/video57?calib={cal}")
    assert exit_status(info.value) == 3
    # Checked before any camera is opened: 3e6 s overflowed OpenCV's milliseconds, 0.0001 s became 0 ms, its default.
    for bad in ("inf", "0", "nan", "3e6", "0.0001", "x"):
        with pytest.raises(ConfigError, match=rf"^--tracker: timeout: expected seconds in \[0.001, 3600\], "
                                              rf"got '{bad}'$"):
            open_tracker(f"overhead:{tmp_path}/nothing.avi?calib={cal}&timeout={bad}")


def test_a_camera_is_asked_for_the_frame_size_of_its_calibration(tmp_path, monkeypatch):
    """A V4L2 camera opens at 640x480 whatever it can do: the tracker asks for its calibration's size, calibrate-field
    for --size; a file or a stream is read at the size it holds."""
    import tasks.hardware.tracker as tracker

    asked: dict[str, dict[int, float]] = {}

    class Camera:  # cv2.VideoCapture of a device that opens (none exists here), recording what it is asked
        def __init__(self, source, *args):
            self.source = str(source)
            asked[self.source] = {}

        def isOpened(self):  # noqa: N802 - OpenCV's name
            return True

        def set(self, prop, value):
            asked[self.source][prop] = value
            return True

    monkeypatch.setattr(tracker.cv2, "VideoCapture", Camera)
    for source in ("0", "/dev/video2", "http://127.0.0.1:1/o.mjpg", str(tmp_path / "o.avi")):
        tracker.open_capture(source, size=(1920, 1080))
    width, height = cv2.CAP_PROP_FRAME_WIDTH, cv2.CAP_PROP_FRAME_HEIGHT
    assert asked["0"] == asked["/dev/video2"] == {width: 1920, height: 1080}
    assert asked["http://127.0.0.1:1/o.mjpg"] == asked[str(tmp_path / "o.avi")] == {}
    cal = tmp_path / "field.json"
    write_field_calibration(cal, calibrate_from_markers(draw(), FIELD))  # 1280x960
    monkeypatch.setattr(tracker, "OverheadTracker", lambda cap, *a, **kw: cap)
    tracker.open_tracker(f"overhead:/dev/video4?calib={cal}")
    assert asked["/dev/video4"] == {width: 1280, height: 960}


def test_the_robot_environment_needs_no_operator(calib):
    """Reset, one action, then the camera sees the ball in the goal: the episode ends as a goal, nobody typed."""
    start = draw((0.0, 0.0, 0.0), (0.4, 0.0))
    goal = draw((0.6, 0.0, 0.0), (FIELD.half_length + 0.1, 0.1))
    tx = DryTransmitter()
    ex = ActionExecutor(tx, hold_s=0.01, pause_s=0.0, watchdog_s=None, handle_signals=False)
    env = RobotEnv(ex, _tracker([start, start, goal, goal], calib), task="scoring_test")
    ts = env.reset()
    assert ts.first() and env.estimate_age_s == {"robot": 0.0, "ball": 0.0}
    ts = env.step(0)
    assert ts.last() and env.outcome == "success" and ts.reward == pytest.approx(999.0)
    env.close()
    assert tx.sent == ["stop", "walk_forward", "stop", "stop"]


def test_calibrate_field_command(tmp_path, capsys):
    from tasks.hardware.cli import main

    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), draw())
    out = tmp_path / "field.json"
    assert main(["calibrate-field", "--camera", str(image), "--out", str(out), "--camera-at", "0,0,4"]) == 0
    assert load_field_calibration(out).camera_xyz == (0.0, 0.0, 4.0)
    assert "rms" in capsys.readouterr().out
    hl, hw = FIELD.half_length, FIELD.half_width
    corners = " ".join(f"{u:.1f},{v:.1f}" for u, v in floor_to_image([(-hl, hw), (hl, hw), (hl, -hw), (-hl, -hw)]))
    assert main(["calibrate-field", "--camera", str(image), "--out", str(out), "--corners", corners]) == 0
    assert load_field_calibration(out).method == "corners"
    assert main(["calibrate-field", "--camera", str(image), "--out", str(out), "--corners", "1,2 3"]) == 2
    assert "--corners" in capsys.readouterr().err
    assert main(["calibrate-field", "--camera", str(tmp_path / "none.png"), "--out", str(out)]) == 2
    assert Path(out).exists()
    capsys.readouterr()
    assert main(["calibrate-field", "--camera", "0", "--out", str(out), "--size", "1920"]) == 2
    assert "expected WIDTHxHEIGHT in pixels (e.g. 1920x1080), got '1920'" in capsys.readouterr().err
    for not_a_camera in (str(image), "http://127.0.0.1:1/overhead.mjpg"):  # a file or a stream holds its own size
        assert main(["calibrate-field", "--camera", not_a_camera, "--out", str(out), "--size", "1920x1080"]) == 2
        assert "--size is asked of a camera (an index or a device)" in capsys.readouterr().err


# -- the factory and the source wrappers -------------------------------------------------------------------------------
def test_bad_source_specs_fail_before_any_device_is_opened(tmp_path):
    from tasks.hardware import make_robot_env

    for kw, what in (({"tracker": "overhead:0"}, "calib=FILE"), ({"perception": "camera:0"}, "camera:DEVICE"),
                     ({"tracker": "webcam:0"}, "--tracker: expected one of camera:..., overhead:..."),
                     # A typo in the head camera's parameters is named, not read as part of the file's name.
                     ({"perception": "camera:http://h:1/head.mjpg?calib=head.json&x=1"},
                      "unknown parameter 'x'; the head camera takes calib=FILE only"),
                     ({"perception": "camera:0?calib=a.json&calib=b.json"}, "parameter 'calib' given twice")):
        with pytest.raises(ConfigError, match=re.escape(what)):
            make_robot_env(f"serial://{tmp_path}/ttyNOPE", **kw)  # no DeviceLostError: the spec is checked first


def test_factory_with_a_tracker_prompts_only_for_resets(calib, monkeypatch):
    import io

    from tasks.hardware import make_robot_env

    typed = io.StringIO("\n")
    monkeypatch.setattr("sys.stdin", typed)
    prompts = io.StringIO()
    monkeypatch.setattr("sys.stderr", prompts)
    start = draw((-0.6, 0.0, 0.0), (0.4, 0.3))
    out = draw((-0.4, 0.0, 0.0), (0.5, FIELD.half_width + 0.1))
    frames = [start, start, start, out, out]  # the first one is the reset prompt's live view
    env = make_robot_env("dry:", tracker=_tracker(frames, calib), hold_s=0.01, pause_s=0.0,
                         watchdog_s=None, handle_signals=False)
    from tasks.soccer import SCORING_BALL_ANGLES_DEG

    env.reset()
    phi = math.radians(SCORING_BALL_ANGLES_DEG[0])
    r = FIELD.centre_circle_radius
    assert f"place the ball at position 1 of 10 ({r * math.cos(phi):+.2f}, {r * math.sin(phi):+.2f}) m" \
        in prompts.getvalue() and "(live view: " in prompts.getvalue()
    ts = env.step(0)
    assert ts.last() and env.outcome == "failure" and typed.read() == ""
    env.close()


def test_the_reset_prompt_shows_where_the_ball_goes_in_the_live_view(calib, monkeypatch, tmp_path):
    import io

    from tasks.hardware.sources import ResetPrompt

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    frame = draw((-0.6, 0.0, 0.0), (0.4, 0.3))
    tracker = _tracker([frame, frame], calib)
    out = io.StringIO()
    prompt = ResetPrompt(io.StringIO("\n"), out, FIELD, live_view=tracker.live_view, view_path=str(tmp_path / "v.png"))
    prompt.reset("scoring_test", 3)
    assert f"(live view: {tmp_path / 'v.png'})" in out.getvalue() and "position 4 of 10" in out.getvalue()
    shown = cv2.imread(str(tmp_path / "v.png"))
    ball = prompt.targets("scoring_test", 3)["ball"]
    u, v = np.round(calib.to_image(np.array([ball]))[0]).astype(int)
    ring = max(6, shown.shape[0] // 60)
    assert (shown[v, u + ring] == 255).all() and not (frame[v, u + ring] == 255).all()  # the ring is drawn in
    assert shown[v, u].tolist() == frame[v, u].tolist()  # its centre leaves the floor visible


def test_the_operator_console_tells_where_to_put_robot_and_ball_as_the_camera_s_prompt_does():
    """Without a camera the operator places robot and ball by hand: at the coordinates the simulation uses."""
    import io

    from tasks.hardware.perception import OperatorConsole
    from tasks.hardware.sources import ResetPrompt
    from tasks.soccer import scoring_situation

    out = io.StringIO()
    OperatorConsole(io.StringIO("\n"), out).reset("scoring_test", 13)
    robot, ball = scoring_situation(FIELD, 3)
    told = ResetPrompt(field=FIELD).where("scoring_test", 13)
    assert told in out.getvalue() and f"position 4 of 10 ({ball[0]:+.2f}, {ball[1]:+.2f}) m" in told
    assert f"the robot at ({robot[0]:+.2f}, {robot[1]:+.2f}) m" in told


def test_the_live_view_without_windows_in_opencv_still_writes_the_view(calib, monkeypatch, tmp_path):
    """The project installs opencv-python-headless: on an operator's desktop (DISPLAY set) `cv2.imshow` raises, and
    the reset prompt must go on with the PNG instead of ending the run with a traceback."""
    calls = []

    def imshow(*args):  # what the headless build does
        calls.append(args[0])
        raise cv2.error("OpenCV(4.10.0) window.cpp:1301: error: (-2:Unspecified error) The function is not implemented")

    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(cv2, "imshow", imshow)
    frame = draw((-0.6, 0.0, 0.0), (0.4, 0.3))
    tracker = _tracker([frame] * 4, calib)
    for name in ("a.png", "b.png"):
        assert Path(tracker.live_view({"ball": (0.4, 0.3)}, tmp_path / name)).is_file()
    assert calls == ["robosapien: reset"]  # tried once, then the PNG alone


class _Camera:
    """A live camera on a simulated clock: a frame every 1/fps s, queued until grabbed; a grab decodes for 2 ms."""

    def __init__(self, fps: float, queued: int) -> None:
        self.fps, self.now, self.grabbed, self.last = fps, queued / fps, 0, -1

    def get(self, prop: int) -> float:
        return self.fps if prop == cv2.CAP_PROP_FPS else 0.0

    def grab(self) -> bool:
        arrived = math.floor(self.now * self.fps + 1e-9)  # frames 0..arrived are out of the camera
        if arrived <= self.last:  # none waiting: wait for the next one
            self.now = (self.last + 1) / self.fps
            arrived = self.last + 1
        self.last += 1
        self.now += 0.002
        self.grabbed += 1
        return True

    def retrieve(self):
        return True, np.full((4, 4, 3), self.last, np.uint8)

    def clock(self) -> float:
        return self.now


@pytest.mark.parametrize("fps", [15.0, 30.0, 60.0, 90.0])
def test_the_newest_frame_comes_within_a_few_frames_at_any_frame_rate(fps):
    from tasks.hardware.tracker import FrameReader

    cam = _Camera(fps, queued=4)
    reader = FrameReader(cam, live=True, clock=cam.clock)
    frame = reader.latest()
    assert cam.grabbed <= 4 + 3, cam.grabbed  # the queue, then one or two fresh frames (at 60 fps it drained 200)
    assert frame[0, 0, 0] == cam.last and cam.now - cam.last / fps < 0.0025  # the one that just came in


@pytest.mark.parametrize("fps", [10.0, 30.0, 60.0])
def test_a_read_right_after_another_takes_a_fresh_frame_without_draining(fps):
    # Nothing queues between two reads in a row, so every grab waits for the camera: the wait cannot tell a fresh frame
    # from a queued one there, and the reader must not drain max_drop frames (20 s at 10 fps).
    from tasks.hardware.tracker import FrameReader

    cam = _Camera(fps, queued=4)
    reader = FrameReader(cam, live=True, clock=cam.clock)
    first = int(reader.latest()[0, 0, 0])
    cam.grabbed, t0 = 0, cam.now
    second = int(reader.latest()[0, 0, 0])
    assert cam.grabbed <= 3 and cam.now - t0 <= 3.0 / fps + 0.01, (cam.grabbed, cam.now - t0)
    assert second > first  # a frame taken after the first read
    cam.now += 1.0  # a second later, the frames made meanwhile are queued: all of them are dropped again
    cam.grabbed = 0
    third = reader.latest()[0, 0, 0]
    assert third == cam.last and cam.grabbed >= math.floor(1.0 * fps) - 1


def test_a_camera_index_is_a_live_source():
    from tasks.hardware.tracker import is_live

    assert is_live(0) and is_live("0") and is_live("/dev/video2") and is_live("http://pi:8080/stream.mjpg")
    assert not is_live("field.mp4") and not is_live("frames/0001.png")


def test_merged_sources_take_each_piece_from_whoever_measured_it():
    from tasks.hardware.perception import Measurement
    from tasks.hardware.sources import Merged

    class Fixed:
        def __init__(self, m):
            self.m, self.closed = m, False

        def reset(self, task, episode):
            pass

        def measure(self):
            return self.m

        def close(self):
            self.closed = True

    a = Fixed(Measurement(robot_pose=(0, 0, 0), fallen=False, outcome="none"))
    b = Fixed(Measurement(ball_ego=(0.3, 0.1), robot_pose=(9, 9, 9), outcome="success"))
    m = Merged([a, b]).measure()
    assert m.robot_pose == (0, 0, 0) and m.ball_ego == (0.3, 0.1) and m.outcome == "success" and m.fallen is False
    assert Merged([Fixed(Measurement())]).measure().outcome is None


def test_markers_command_writes_each_marker_whole(tmp_path):
    import io

    from tasks.hardware import markers
    from tasks.hardware.cli import main
    from tasks.hardware.tracker import MARKER_SIZE_M

    out = io.StringIO()
    assert main(["markers", "--out", str(tmp_path / "print"), "--px", "200"], stdout=out) == 0
    assert f"at {MARKER_SIZE_M * 100:g} cm edge to edge" in out.getvalue() and "at 8 cm" in out.getvalue()
    files = sorted((tmp_path / "print").iterdir())
    assert [f.name for f in files] == [f"marker_{i}.png" for i in sorted((markers.ROBOT_MARKER_ID,
                                                                           *markers.CORNER_MARKER_IDS))]
    for f in files:  # each file is that marker's own image, whole (no temporary name left behind)
        img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        marker_id = int(f.stem.split("_")[1])
        np.testing.assert_array_equal(img, markers.marker_image(marker_id, 200))
    # A larger robot marker, for a camera with fewer pixels across the field: printed at its size, and the tracker
    # told it.
    out = io.StringIO()
    assert main(["markers", "--out", str(tmp_path / "big"), "--robot-size", "0.12"], stdout=out) == 0
    assert "black square at 12 cm edge to edge (marker_0.png 16.0 cm wide" in out.getvalue(), out.getvalue()
    assert out.getvalue().rstrip().endswith("centre 8 cm behind the head's and track with marker_size=0.12"
                                            "&marker_offset=-0.08")


def _click(clicker, u, v, button=1):
    from matplotlib.backend_bases import MouseEvent

    x, y = clicker.axes.transData.transform((u, v))
    clicker.figure.canvas.callbacks.process("button_press_event", MouseEvent("button_press_event",
                                                                            clicker.figure.canvas, x, y, button))


def _key(clicker, key):
    from matplotlib.backend_bases import KeyEvent

    clicker.figure.canvas.callbacks.process("key_press_event", KeyEvent("key_press_event", clicker.figure.canvas, key))


def test_corners_clicked_in_the_window_give_the_markers_homography(calib):
    """`--corners click`: matplotlib's own mouse and key events on the figure (no display needed to deliver them)."""
    import matplotlib

    matplotlib.use("agg")
    from tasks.hardware import markers
    from tasks.hardware.corner_clicker import CornerClicker
    from tasks.hardware.errors import OperatorAbort
    from tasks.hardware.tracker import calibrate_from_corners

    frame = draw()
    truth = calib.to_image(np.array([markers.corner_positions(FIELD)[i] for i in markers.CORNER_MARKER_IDS]))
    clicker = CornerClicker(frame)
    _click(clicker, *truth[0])
    _click(clicker, 5.0, 5.0, button=3)  # a right click is no corner
    _click(clicker, 10.0, 10.0)
    _key(clicker, "backspace")  # ... and a wrong one is taken back
    assert "click corner 2 (+L/2, +W/2)" in clicker.axes.get_title()
    for uv in truth[1:]:
        _click(clicker, *uv)
    assert clicker.done and not clicker.aborted
    np.testing.assert_allclose(clicker.points, truth, atol=1e-6)
    clicked = calibrate_from_corners(clicker.points, (frame.shape[1], frame.shape[0]), FIELD, camera_xyz=CAMERA_XYZ)
    np.testing.assert_allclose(clicked.to_field(truth[:1]), calib.to_field(truth[:1]), atol=1e-6)
    with pytest.raises(OperatorAbort, match="2 of 4"):  # Escape stops; nothing is written
        stopped = CornerClicker(frame)
        _click(stopped, *truth[0])
        _click(stopped, *truth[1])
        _key(stopped, "escape")
        stopped.run()


def test_corners_click_without_a_display_says_what_to_do_instead(tmp_path, capsys):
    import matplotlib

    from tasks.hardware.cli import main

    matplotlib.use("agg")
    image = tmp_path / "snap.png"
    cv2.imwrite(str(image), draw())
    assert main(["calibrate-field", "--camera", str(image), "--out", str(tmp_path / "f.json"), "--corners",
                 "click"]) == 2
    assert "no window can open here" in capsys.readouterr().err
    assert not (tmp_path / "f.json").exists()


def test_a_markers_tilt_is_its_squeeze_not_its_size():
    """The tilt from the square's shape: a tilt about a side or a diagonal reads as itself; a marker read a little
    small (the contour's corners inside its edges, a wrong marker height) reads flat, as the area against the true
    one did not (0.95 of the side read about 25 deg)."""
    from tasks.hardware.tracker import marker_tilt_deg

    square = 0.04 * np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])
    assert marker_tilt_deg(square + 0.5) == pytest.approx(0.0, abs=1e-6)
    assert marker_tilt_deg(0.95 * square) == pytest.approx(0.0, abs=1e-6)
    about_a_side = square * np.array([1.0, math.cos(math.radians(30))])
    assert marker_tilt_deg(about_a_side) == pytest.approx(30.0, abs=1e-6)
    c, s = math.cos(math.radians(45)), math.sin(math.radians(45))
    turn = np.array([[c, -s], [s, c]])
    about_a_diagonal = (square @ turn.T) * np.array([1.0, math.cos(math.radians(40))]) @ turn
    assert marker_tilt_deg(about_a_diagonal) == pytest.approx(40.0, abs=1e-6)


def test_a_larger_markers_plate_sits_further_back_unless_told_otherwise(calib):
    """The marker's offset follows from its size, in the tracker and in the emulator's cameras alike."""
    from tasks.hardware.sim_cameras import SimCameras
    from tasks.hardware.tracker import MARKER_OFFSET_M, OverheadTracker

    assert OverheadTracker(None, calib, live=False).marker_offset_m == MARKER_OFFSET_M == -0.06
    assert OverheadTracker(None, calib, live=False, marker_size_m=0.12).marker_offset_m == pytest.approx(-0.08)
    assert OverheadTracker(None, calib, live=False, marker_size_m=0.12, marker_offset_m=-0.05).marker_offset_m == -0.05
    assert SimCameras(views=("overhead",), marker_size_m=0.16).marker_offset_m == pytest.approx(-0.10)
