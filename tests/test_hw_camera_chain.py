"""The emulator's cameras over MJPEG, and the whole chain with no ground truth and no typing:
overhead frames -> tracker -> policy -> IR codes on the serial line -> the emulated robot."""

from __future__ import annotations

import os
import time
import urllib.error
import urllib.request
from typing import NamedTuple

import cv2
import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from tasks.behaviors import HandCodedPolicy  # noqa: E402
from tasks.hardware import make_robot_env  # noqa: E402
from tasks.hardware.emulator import DmControlBackend  # noqa: E402
from tasks.hardware.errors import ConfigError, DeviceLostError, exit_status  # noqa: E402
from tasks.hardware.rig import EmulatedRig  # noqa: E402
from tasks.hardware.sim_cameras import SimCameras  # noqa: E402
from tasks.hardware.tracker import load_field_calibration, open_tracker  # noqa: E402
from tests.conftest import SMALL, handcoded_durations  # noqa: E402

HEAD_POSITIONS, HEAD_POSITIONS_SMALL = (0, 4, 8), (4,)  # scoring positions of the head-camera closed-loop test


@pytest.fixture
def rig(tmp_path):
    r = EmulatedRig(DmControlBackend(seed=0, cameras=SimCameras(views=("overhead", "head"))), tmp_path)
    yield r
    r.close()


def test_a_rig_without_cameras_is_the_link_alone(tmp_path):
    from tasks.hardware.transmitters import open_transmitter

    with EmulatedRig(DmControlBackend(seed=0), tmp_path) as rig:
        with open_transmitter(rig.url) as tx:
            assert tx.request("PING", timeout=10).startswith("PONG robosapien-emulator")
        with pytest.raises(RuntimeError, match="no overhead view"):
            rig.tracker_spec()
        with pytest.raises(RuntimeError, match="no head view"):
            rig.camera_spec()
    assert list(tmp_path.iterdir()) == []  # no calibration was made, and none is claimed


def test_the_emulator_streams_both_views(rig):
    for view, size in (("overhead", (1600, 1200)), ("head", (320, 240))):
        cap = cv2.VideoCapture(rig.mjpeg.url(view), cv2.CAP_FFMPEG)
        ok, frame = cap.read()
        cap.release()
        assert ok and (frame.shape[1], frame.shape[0]) == size, view
    with urllib.request.urlopen(rig.mjpeg.url("overhead", still=True), timeout=10) as reply:
        assert reply.headers["Content-Type"] == "image/jpeg" and reply.read(3) == b"\xff\xd8\xff"
    with pytest.raises(urllib.error.HTTPError, match="404"):
        urllib.request.urlopen(rig.mjpeg.url("side"), timeout=10)
    calib = load_field_calibration(rig.field_calibration)
    assert calib.image_size == (1600, 1200) and calib.rms_m < 0.005 and calib.camera_xyz == rig.backend.cameras.camera_xyz


def test_the_tracker_measures_the_emulated_robot(rig):
    tracker = open_tracker(rig.tracker_spec())
    try:
        m = tracker.measure()
    finally:
        tracker.close()
    physics = rig.backend.physics
    truth, ball = physics.robot_pose(), physics.ball_position()
    assert abs(m.robot_pose[0] - truth[0]) < 0.02 and abs(m.robot_pose[1] - truth[1]) < 0.02
    assert abs(m.robot_pose[2] - truth[2]) < 0.05
    assert abs(m.ball_xy[0] - ball[0]) < 0.02 and abs(m.ball_xy[1] - ball[1]) < 0.02
    assert m.fallen is False and m.outcome == "none"


def test_a_stream_that_stops_is_a_hardware_fault(rig):
    env = make_robot_env(rig.url, tracker=rig.tracker_spec(timeout=1), watchdog_s=None)
    try:
        env.reset()
        rig.mjpeg.stop()
        t0 = time.monotonic()
        with pytest.raises(DeviceLostError, match="stream stopped|could not be decoded") as info:
            env.step(0)
        assert exit_status(info.value) == 3 and time.monotonic() - t0 < 30
    finally:
        env.close()
    sends = [line for line in rig.emulator.received if line.startswith("SEND")]
    assert sends[-1] == "SEND 8E"  # the robot was stopped


class _Counted:
    """A capture whose release is recorded."""

    def __init__(self, cap, released: list) -> None:
        self.cap, self._released = cap, released

    def release(self) -> None:
        self._released.append(self)
        self.cap.release()

    def __getattr__(self, name: str):
        return getattr(self.cap, name)


def test_environments_on_one_camera_share_its_stream(rig, monkeypatch):
    """The learner's training and scoring environments on one `--tracker` spec: a webcam refuses a second streaming
    handle, so the camera is opened once, and released with the last environment (and after an open that failed)."""
    import tasks.hardware.tracker as tracker

    opened, released = [], []
    real = tracker.open_capture

    def counting(*args, **kw):
        opened.append(_Counted(real(*args, **kw), released))
        return opened[-1]

    monkeypatch.setattr(tracker, "open_capture", counting)
    spec = rig.tracker_spec()
    training = make_robot_env(rig.url, tracker=spec, watchdog_s=None)
    scoring = make_robot_env(rig.url, tracker=spec, watchdog_s=None)
    try:
        assert len(opened) == 1
        training.reset()
        training.close()
        assert not released  # the scoring environment still measures with it
        assert scoring.reset().observation["state"].shape == (27,)
    finally:
        training.close()
        scoring.close()
    assert released == opened
    # A later source that fails to open leaves nothing of the earlier one open.
    with pytest.raises(ConfigError, match="nowhere.json"):
        make_robot_env(rig.url, tracker=spec, perception=f"camera:{rig.camera_url('head')}?calib=nowhere.json",
                       watchdog_s=None)
    assert len(opened) == 2 and released == opened


@pytest.mark.slow
def test_handcoded_scores_through_the_camera_chain(tmp_path, capsys):
    """`imitq evaluate --policy handcoded --robot serial://PTY --tracker overhead:http://127.0.0.1:PORT/...`."""
    import json

    from imitq.cli import main as imitq_main

    episodes = 1 if SMALL else 10  # CI: the chain closes the loop once (about 15 s an episode)
    rig = EmulatedRig(DmControlBackend(seed=0, cameras=SimCameras(views=("overhead",))), tmp_path)
    try:
        capsys.readouterr()
        assert imitq_main(["-q", "evaluate", "--policy", "handcoded", "--robot", rig.url, "--tracker",
                           rig.tracker_spec(), "--episodes", str(episodes), "--json"]) == 0
        res = json.loads(capsys.readouterr().out)
    finally:
        rig.close()
    outcomes = [r["outcome"] for r in res["results"]]
    goals = outcomes.count("success")
    print(f"camera chain: {goals}/{episodes} goals, {outcomes}, mean {res['mean_duration_s']:.1f} s")
    # No ground truth reached the host: the emulator was never asked what it knows.
    assert not any(line.startswith("PERCEIVE") for line in rig.emulator.received)
    assert [r["situation"] for r in res["results"]] == list(range(episodes))  # the scoring positions, in order
    assert goals >= (episodes if SMALL else 9), outcomes
    _assert_not_slower_than_the_truth(res, handcoded_durations(range(episodes)))


def _assert_not_slower_than_the_truth(res: dict, truth: list[float]) -> None:
    """The bar for the robot's own view: its goals take at most 1.25x the ground-truth duration, over the
    same starts."""
    ok = [(r["duration_s"], t) for r, t in zip(res["results"], truth, strict=True) if r["outcome"] == "success"]
    assert np.mean([d for d, _ in ok]) <= 1.25 * np.mean([t for _, t in ok]), ok


def test_the_head_camera_from_a_spec_measures_the_posts(rig):
    """`perception="camera:URL?calib=FILE"`: the head camera's stream, through tasks.perception's CameraSource."""
    env = make_robot_env(rig.url, perception=rig.camera_spec(), watchdog_s=None)
    try:
        env.reset()
        m = env.last_measurement
    finally:
        env.close()
    assert m.left_post_ego is not None and m.right_post_ego is not None  # the pose comes from the two posts
    truth = rig.backend.physics.robot_pose()
    assert abs(env._est["robot"][0][0] - truth[0]) < 0.3 and abs(env._est["robot"][0][1] - truth[1]) < 0.3


@pytest.mark.parametrize("size, marker_m, blur", [((1280, 720), 0.08, 0.0), ((640, 480), 0.12, 0.0),
                                                   ((1920, 1080), 0.08, 1.0)])
def test_a_webcam_and_marker_of_another_size_track_the_robot_anywhere(size, marker_m, blur):
    """A 16:9 camera gets a lens covering what the 4:3 one does across the field (the corner markers and a robot put
    down beyond a side line stay in view), and a tracker told the marker's size reads a standing robot as standing;
    a marker 20 pixels across through a soft lens too (its cells' bits read from 8 x 8 rectified pixels)."""
    import math

    import tasks
    from tasks.hardware.tracker import OverheadTracker, calibrate_from_markers

    cams = SimCameras(views=("overhead",), overhead_size=size, marker_size_m=marker_m, overhead_blur_px=blur)
    env = tasks.load("training", seed=0)
    tracker, errors = None, []
    try:
        for _ in range(6):
            env.reset()
            frame = cams.frames(env.physics)["overhead"]
            assert frame.shape[:2] == (size[1], size[0])
            if tracker is None:
                top, _ = cams.head_top(env.physics)
                tracker = OverheadTracker(None, calibrate_from_markers(frame, camera_xyz=cams.camera_xyz), live=False,
                                          marker_size_m=marker_m, marker_height_m=float(top[2]))
            view, truth = tracker.view(frame), env.physics.robot_pose()
            # Standing: far from a fall vote (50 deg), and not biased by the marker's few pixels (read by its area
            # against the true one, a 13-pixel marker stood at about 30 deg).
            assert view.robot_pose is not None and view.tilt_deg < 25, (truth, view.tilt_deg)
            errors.append(math.hypot(view.robot_pose[0] - truth[0], view.robot_pose[1] - truth[1]))
    finally:
        cams.close()
    assert max(errors) < 0.01, errors


def test_a_soft_lens_loses_a_marker_too_few_pixels_across():
    """`overhead_blur_px`: 13 pixels across (an 8 cm marker on a 720p camera) are found sharp, not through a lens
    blurring by 1 pixel; the corner markers, 2.5 times larger, still are."""
    from tasks.hardware.tracker import detect_markers

    backend = DmControlBackend(seed=0)
    backend.reset("scoring_test", 0)
    seen = {}
    for blur in (0.0, 1.0):
        cams = SimCameras(views=("overhead",), overhead_size=(1280, 720), overhead_blur_px=blur)
        try:
            seen[blur] = set(detect_markers(cams.frames(backend.physics)["overhead"]))
        finally:
            cams.close()
    assert seen == {0.0: {0, 1, 2, 3, 4}, 1.0: {1, 2, 3, 4}}, seen
    with pytest.raises(ValueError, match="overhead_blur_px"):
        SimCameras(overhead_blur_px=-1)


def test_a_fallen_simulated_robot_is_seen_fallen():
    """The simulated robot laid on its back: its head marker turns away from the overhead camera."""
    import math

    import mujoco
    import numpy as np

    from tasks.hardware.tracker import OverheadTracker, calibrate_from_markers
    from tests.hw_frames import FrameList

    cams = SimCameras(views=("overhead",))
    backend = DmControlBackend(seed=0, cameras=cams)
    backend.reset("scoring_test", 0)
    physics = backend.physics
    standing = backend.frames()["overhead"]
    calib = calibrate_from_markers(standing, camera_xyz=cams.camera_xyz)
    top, _ = cams.head_top(physics)
    truth = physics.robot_pose()
    qpos = physics.named.data.qpos["root"]
    qpos[2] = 0.08
    half = math.radians(-85) / 2  # pitched backwards about the robot's y axis, onto its back
    qpos[3:7] = (math.cos(half), 0.0, math.sin(half), 0.0)
    mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
    lying = backend.frames()["overhead"]
    cams.close()
    tracker = OverheadTracker(FrameList([standing] * 3 + [lying] * 3), calib, live=False,
                              marker_height_m=float(top[2]), frames=3, fall_frames=3)
    up = tracker.measure()
    assert up.fallen is False and np.hypot(*(np.array(up.robot_pose[:2]) - truth[:2])) < 0.02
    down = tracker.measure()
    assert down.fallen is True and down.outcome == "fall"


@pytest.mark.slow
@pytest.mark.skipif(SMALL, reason="trains a setup-iv policy first (about 3 minutes); full size only")
def test_a_setup_iv_policy_scores_through_the_camera_chain(tmp_path, capsys):
    """The same command with a learned policy: teach, train setup iv in the simulation, then play it on the emulator
    through the overhead tracker (no ground truth, no typing)."""
    import json

    from imitq.cli import main as imitq_main

    teacher, run = tmp_path / "teacher", tmp_path / "iv"
    assert imitq_main(["-q", "teach", "--episodes", "36", "--out", str(teacher)]) == 0
    assert imitq_main(["-q", "train", "--setup", "iv", "--trials", "60", "--teacher-data", str(teacher),
                       "--out", str(run)]) == 0
    rig = EmulatedRig(DmControlBackend(seed=0, cameras=SimCameras(views=("overhead",))), tmp_path)
    try:
        capsys.readouterr()
        assert imitq_main(["-q", "evaluate", "--policy", str(run), "--robot", rig.url, "--tracker",
                           rig.tracker_spec(), "--episodes", "10", "--json"]) == 0
        res = json.loads(capsys.readouterr().out)
    finally:
        rig.close()
    outcomes = [r["outcome"] for r in res["results"]]
    print(f"camera chain, setup iv: {outcomes.count('success')}/10 goals, mean {res['mean_duration_s']:.1f} s")
    assert not any(line.startswith("PERCEIVE") for line in rig.emulator.received)
    assert outcomes.count("success") >= 9, outcomes
    # The same policy from the simulator's exact state is the bar for its goals' durations.
    capsys.readouterr()
    assert imitq_main(["-q", "evaluate", "--policy", str(run), "--episodes", "10", "--json"]) == 0
    _assert_not_slower_than_the_truth(res, [r["duration_s"] for r in json.loads(capsys.readouterr().out)["results"]])


class HeadCameraRun(NamedTuple):
    seen: list[str]  # the outcomes the robot environment reported
    truth: list[str]  # ... and the simulation's
    errors: np.ndarray  # the belief's position error (m) after every action
    durations: list[float]  # each episode's simulated time (s)


def _head_camera_episodes(tmp_path, positions, *, gait=None, odometry=None, **world_model) -> HeadCameraRun:
    """The scoring test through the emulator's head-camera MJPEG stream alone (CameraSource, the robot environment's
    world model, the hand-coded behaviour). `gait`: GaitParams fields of the emulated robot; `odometry`:
    make_robot_env's; `world_model`: WorldModelParams fields that differ (a world model made here, without
    `odometry`)."""
    from dataclasses import replace

    from tasks.gait import GaitParams
    from tasks.perception.world_model import WorldModel, WorldModelParams

    robot = {"gait_params": GaitParams(**gait)} if gait else {}
    rig = EmulatedRig(DmControlBackend(seed=0, cameras=SimCameras(views=("head",)), **robot), tmp_path)
    backend = rig.backend
    try:
        wm = WorldModel(params=replace(WorldModelParams(), **world_model)) if world_model else None
        env = make_robot_env(rig.url, perception=rig.camera_spec(), world_model=wm, odometry=odometry, watchdog_s=None)
        wm = env.world_model
        seen, truth, errors, durations = [], [], [], []
        try:
            for k in positions:
                policy = HandCodedPolicy()
                ts = env.reset(position=k)
                while not ts.last():
                    ts = env.step(policy(ts.observation["state"]))
                    errors.append(np.hypot(*(backend.physics.robot_pose()[:2] - wm.pose[:2])))
                seen.append(env.outcome)
                truth.append(backend._env.task.outcome)
                durations.append(round(backend.physics.data.time, 6))
        finally:
            env.close()
    finally:
        rig.close()
    assert not any(m.startswith("PERCEIVE") for m in rig.emulator.received)  # no ground truth reached the host
    return HeadCameraRun(seen, truth, np.asarray(errors), durations)


@pytest.mark.slow
def test_the_head_cameras_line_points_localise_the_robot_in_the_closed_loop(tmp_path):
    """The robot's own camera alone, through the real-camera code: the field markings' points (CameraSource ->
    Measurement.line_points_ego -> the world model) keep the belief's position error well below the posts-only one,
    and the robot scores (a small version of benchmarks/bench_hw_head_camera.py)."""
    positions = HEAD_POSITIONS_SMALL if SMALL else HEAD_POSITIONS
    run = _head_camera_episodes(tmp_path, positions)
    posts_only = _head_camera_episodes(tmp_path, positions, field_lines=False).errors
    p90, p90_posts = np.percentile(run.errors, 90), np.percentile(posts_only, 90)
    truth = [round(t, 6) for t in handcoded_durations(positions)]
    print(f"head camera, positions {positions}: {run.seen} (simulation: {run.truth}) in {run.durations} s (from the "
          f"exact state {truth} s); position error p90 {100 * p90:.1f} cm with line points, {100 * p90_posts:.1f} cm "
          "posts only")
    assert run.truth == ["success"] * len(positions) and run.seen == run.truth
    assert np.mean(run.durations) <= 1.25 * np.mean(truth)
    assert p90 < 0.5 * p90_posts and p90 < 0.04
