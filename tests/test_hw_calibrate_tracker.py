"""The primitive calibration measured by the overhead camera (`calibrate --tracker`): nothing typed, against the
emulated robot's true displacements, through the whole chain (IR codes on a pty, MJPEG frames, the ArUco tracker)."""

from __future__ import annotations

import io
import json
import math
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from tasks.hardware.calibrate import BY_OPERATOR, displacement, load_calibration, load_partial  # noqa: E402
from tasks.hardware.cli import main as hw_main  # noqa: E402
from tasks.hardware.emulator import DmControlBackend  # noqa: E402
from tasks.hardware.errors import CalibrationError  # noqa: E402
from tasks.hardware.executor import ACTIONS  # noqa: E402
from tasks.hardware.rig import EmulatedRig  # noqa: E402
from tasks.hardware.sim_cameras import SimCameras  # noqa: E402


class RecordingBackend(DmControlBackend):
    """The emulator's simulation, recording the robot's true pose before and after every macro action it runs."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.moves: list[tuple[int, tuple[float, ...], tuple[float, ...]]] = []

    def step(self, action: int) -> None:
        before = tuple(self.physics.robot_pose().tolist())
        super().step(action)
        self.moves.append((action, before, tuple(self.physics.robot_pose().tolist())))


def test_displacement_is_taken_in_the_start_frame():
    # Facing +y (90 deg) and moving +y by 0.1 m is 0.1 m forward; a turn across +-180 deg wraps.
    d = displacement((1.0, 2.0, math.pi / 2), (1.0, 2.1, math.pi / 2 + math.radians(10)))
    assert d == pytest.approx({"dx": 0.1, "dy": 0.0, "dyaw": 10.0}, abs=1e-9)
    d = displacement((0.0, 0.0, math.radians(175)), (0.0, 0.0, math.radians(-175)))
    assert d["dyaw"] == pytest.approx(10.0)
    d = displacement((0.0, 0.0, 0.0), (0.0, 0.05, 0.0))
    assert d == pytest.approx({"dx": 0.0, "dy": 0.05, "dyaw": 0.0}, abs=1e-9)


def test_tracked_calibration_measures_the_robots_true_displacements(tmp_path):
    rig = EmulatedRig(RecordingBackend(seed=0, cameras=SimCameras(views=("overhead",))), tmp_path)
    try:
        out = tmp_path / "calib.json"
        spec = rig.tracker_spec()
        printed = io.StringIO()
        # No input at all: a tracked calibration that asked the operator anything would stop at end of input.
        status = hw_main(["calibrate", "--robot", rig.url, "--out", str(out), "--repeats", "2",
                          "--tracker", spec], stdin=io.StringIO(""), stdout=printed)
        assert status == 0, printed.getvalue()
        moves = list(rig.backend.moves)
    finally:
        rig.close()
    data = json.loads(out.read_text())
    assert data["measured_by"] == spec
    # Round after round: forward, backward, right, left, then again.
    assert [ACTIONS[a] for a, _, _ in moves] == list(ACTIONS) * 2
    truth = {a: [] for a in ACTIONS}
    for action, before, after in moves:
        truth[ACTIONS[action]].append(displacement(before, after))
    for action in ACTIONS:
        measured = data["primitives"][action]["samples"]
        assert len(measured) == 2
        for m, t in zip(measured, truth[action], strict=True):
            # A displacement is the difference of two tracked poses, each good to a few mm and within 2 degrees
            # (the marker's heading; tasks/hardware/README.md, Calibration).
            assert abs(m["dx"] - t["dx"]) < 0.015 and abs(m["dy"] - t["dy"]) < 0.015, (action, m, t)
            assert abs(m["dyaw"] - t["dyaw"]) < 4.0, (action, m, t)
    means = load_calibration(out)
    assert means["walk_forward"]["dx"] > 0.08 and means["walk_backward"]["dx"] < -0.04
    assert means["turn_right"]["dyaw"] < -20 and means["turn_left"]["dyaw"] > 20
    assert not (tmp_path / "calib.json.partial").exists()


class AsleepBackend(DmControlBackend):
    """A robot that takes no command (asleep, out of the transmitter's range, flat batteries): it never moves."""

    def step(self, action: int) -> None:
        pass


def test_a_robot_that_never_moves_is_not_calibrated(tmp_path, capsys):
    rig = EmulatedRig(AsleepBackend(seed=0, cameras=SimCameras(views=("overhead",))), tmp_path)
    try:
        out = tmp_path / "calib.json"
        printed = io.StringIO()
        status = hw_main(["calibrate", "--robot", rig.url, "--out", str(out), "--repeats", "1", "--tracker",
                          rig.tracker_spec()], stdin=io.StringIO("\n" * 10), stdout=printed)
    finally:
        rig.close()
    # zeros would have been a calibration of a robot that stands still, which the world model then predicts with
    assert status != 0 and not out.exists()
    err = capsys.readouterr().err
    assert "no valid measurement for [walk_forward 1/1] after 5 tries" in err, err
    assert printed.getvalue().count("the robot did not move") + err.count("the robot did not move") == 5


def test_a_typed_progress_file_is_not_continued_by_the_tracker(tmp_path):
    progress = tmp_path / "calib.json.partial"
    progress.write_text(json.dumps({"schema": "robosapien-calibration-partial/1", "hold_s": 3.2, "pause_s": 0.4,
                                    "samples": {"walk_forward": [{"dx": 0.1, "dy": 0.0, "dyaw": 0.0}]}}))
    # Written before `measured_by` existed: typed in, so it continues a typed calibration ...
    assert load_partial(progress, hold_s=3.2, pause_s=0.4, measured_by=BY_OPERATOR)["walk_forward"]
    # ... and not a tracked one, which would mix two ways of measuring in one file.
    with pytest.raises(CalibrationError, match="measured_by"):
        load_partial(progress, hold_s=3.2, pause_s=0.4, measured_by="overhead:0?calib=field.json")


def test_a_tracked_progress_file_is_continued_by_the_tracker_under_another_spec(tmp_path):
    progress = tmp_path / "calib.json.partial"
    progress.write_text(json.dumps({"schema": "robosapien-calibration-partial/1", "hold_s": 3.2, "pause_s": 0.4,
                                    "measured_by": "overhead:0?calib=field.json",
                                    "samples": {"walk_forward": [{"dx": 0.1, "dy": 0.0, "dyaw": 0.0}]}}))
    # The same camera and field, the calibration named by its full path this time, a longer timeout.
    again = f"overhead:0?calib={tmp_path / 'field.json'}&timeout=10"
    assert load_partial(progress, hold_s=3.2, pause_s=0.4, measured_by=again)["walk_forward"]
    with pytest.raises(CalibrationError, match="measured_by"):  # a tape measure does not continue it
        load_partial(progress, hold_s=3.2, pause_s=0.4, measured_by=BY_OPERATOR)


def test_a_bad_tracker_spec_exits_2_before_anything_moves(tmp_path, capsys):
    status = hw_main(["calibrate", "--robot", "dry:", "--out", str(tmp_path / "c.json"), "--tracker",
                      "overhead:0"], stdin=io.StringIO(""), stdout=io.StringIO())
    assert status == 2
    err = capsys.readouterr().err
    assert "calib=FILE" in err and len(err.strip().splitlines()) == 1


def test_the_tracker_reads_the_heading_of_a_small_marker_within_a_degree():
    # The emulator's overhead view, the robot turned in place through -45..45 deg: its 8 cm head marker is about 23
    # pixels across, where corner-point refinement read the heading up to 3.9 deg off (lines fitted to the edges: 0.75).
    import mujoco

    import tasks
    from tasks.hardware.sim_cameras import SimCameras
    from tasks.hardware.tracker import OverheadTracker, calibrate_from_markers

    env = tasks.load("scoring_test", seed=0)
    env.task.select_position(1)
    env.reset()
    physics = env.physics
    cams = SimCameras(views=("overhead",))
    try:
        calib = calibrate_from_markers(cams.frames(physics)["overhead"], camera_xyz=cams.camera_xyz)
        top, _ = cams.head_top(physics)
        tracker = OverheadTracker(None, calib, live=False, marker_height_m=float(top[2]))
        start = physics.data.qpos.copy()
        errors = []
        for degrees in range(-45, 46, 5):
            physics.data.qpos[:] = start
            half = math.radians(degrees) / 2
            physics.data.qpos[3:7] = [math.cos(half), 0.0, 0.0, math.sin(half)]  # the trunk's free joint, turned
            mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
            pose = tracker.view(cams.frames(physics)["overhead"]).robot_pose
            truth = physics.robot_pose()
            errors.append(math.degrees((pose[2] - truth[2] + math.pi) % (2 * math.pi) - math.pi))
            assert math.dist(pose[:2], truth[:2]) < 0.005, degrees
    finally:
        cams.close()
    assert max(abs(e) for e in errors) < 1.0, [round(e, 2) for e in errors]
