"""The hobbyist's mistakes next to the commands of tasks/hardware/README.md: one clear line, the right exit status."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tasks.hardware.errors import ConfigError
from tasks.hardware.tracker import parse_tracker_spec


@pytest.mark.parametrize("spec, named", [
    ("overhead:http://127.0.0.1:8090/overhead.mjpg?calib=field.json&marker_hight=0.349", "'marker_hight'"),
    ("overhead:0?calib=field.json&fall_tilt=40&frame=2", "'frame'"),
])
def test_a_mistyped_tracker_parameter_is_named(spec, named):
    # A typo beside calib= must be named, not taken for part of the stream's own query (which then lacks the calib=).
    with pytest.raises(ConfigError, match=f"unknown parameter {named}") as e:
        parse_tracker_spec(spec)
    assert "calib=FILE is needed" not in str(e.value)


def test_a_stream_keeps_its_own_query():
    assert parse_tracker_spec("overhead:http://h/o.mjpg?res=hi&fps=5?calib=f.json") == \
        ("http://h/o.mjpg?res=hi&fps=5", {"calib": "f.json"})
    with pytest.raises(ConfigError, match="calib=FILE is needed"):
        parse_tracker_spec("overhead:http://h/o.mjpg?res=hi")


def _field_json(tmp_path, **fields):
    import json

    from tasks.hardware.tracker import SCHEMA

    data = {"schema": SCHEMA, "image_size": [1600, 1200], "camera": "http://127.0.0.1:8090/overhead.mjpg",
            "homography": [[0.0036, 0.0, -2.9], [0.0, -0.0036, 2.17], [0.0, 0.0, 1.0]], **fields}
    path = tmp_path / "field.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("points", ["x", None, 2.5, True])
def test_a_hand_edited_points_field_names_the_file(tmp_path, points):
    from tasks.hardware.tracker import load_field_calibration

    path = _field_json(tmp_path, points=points)
    with pytest.raises(ConfigError, match=f"field calibration {path}: points: expected"):
        load_field_calibration(path)


def test_a_calibration_for_another_camera_names_its_file(tmp_path):
    import numpy as np

    from tasks.hardware.tracker import OverheadTracker, load_field_calibration
    from tests.hw_frames import FrameList

    path = _field_json(tmp_path)
    tracker = OverheadTracker(FrameList([np.zeros((480, 640, 3), np.uint8)] * 10), load_field_calibration(path),
                              live=False)
    with pytest.raises(ConfigError, match=f"field calibration {path} \\(made on http://.*\\) is for a 1600x1200"):
        tracker.measure()


@pytest.mark.parametrize("option", ["--listen", "--cameras"])
def test_an_emulator_port_in_use_names_its_option(option, capsys):
    # A second emulator started on the README's port: one line naming the option and the address, exit 2.
    import socket

    from tasks.hardware import cli

    with socket.create_server(("127.0.0.1", 0)) as busy:
        where = f"127.0.0.1:{busy.getsockname()[1]}"
        status = cli.main(["emulator", option, where])
    err = capsys.readouterr().err
    assert status == 2
    assert err.startswith(f"error: {option} {where}: cannot listen there") and err.count("\n") == 1, err


def test_head_camera_calibrate_into_a_folder_is_one_line(tmp_path, capsys):
    # `python -m tasks.perception.real calibrate --out calib/` (a folder): refused before the board search, no traceback.
    from tasks.perception.real import main

    (tmp_path / "photos").mkdir()
    assert main(["calibrate", "--images", str(tmp_path / "photos"), "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err == f"error: --out {tmp_path}: is a folder; give a file name\n"


def test_head_camera_measure_with_no_camera_is_a_hardware_fault(tmp_path, capsys):
    # The same exit status as python -m tasks.hardware: a camera that is not there is a fault (3), not bad input (2).
    import json

    from tasks.perception.real import main

    calib = tmp_path / "calib.json"
    calib.write_text(json.dumps({"image_size": [640, 480],
                                 "camera_matrix": [[520.0, 0, 320], [0, 520.0, 240], [0, 0, 1]]}))
    assert main(["measure", "--camera", "/dev/video57", "--calib", str(calib), "--frames", "1"]) == 3
    err = capsys.readouterr().err
    assert err.startswith("hardware error: camera ") and err.count("\n") == 1, err
    # A video file that is not there is a path mistyped: bad input, as python -m tasks.hardware has it.
    assert main(["measure", "--camera", str(tmp_path / "no_such_video.avi"), "--calib", str(calib),
                 "--frames", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: camera ") and "no such file" in err and err.count("\n") == 1, err


def test_markers_into_a_file_names_the_option(tmp_path, capsys):
    from tasks.hardware import cli

    taken = tmp_path / "markers"
    taken.write_text("my notes")
    assert cli.main(["markers", "--out", str(taken)]) == 2
    assert capsys.readouterr().err == f"error: --out {taken}: is a file; give the folder to write marker_<id>.png into\n"
    assert taken.read_text() == "my notes"
    below = taken / "markers"  # a folder inside that file cannot be made
    assert cli.main(["markers", "--out", str(below)]) == 2
    assert capsys.readouterr().err.startswith(f"error: --out {below}: cannot write marker_0.png there (")


def test_a_camera_index_that_does_not_exist_is_one_line(capfd):
    # OpenCV's warnings come from C++ straight to fd 2: capfd sees them where capsys would not.
    from tasks.hardware.errors import DeviceLostError
    from tasks.hardware.tracker import open_capture

    with pytest.raises(DeviceLostError, match="camera '57': cannot be opened"):
        open_capture("57")
    assert "WARN" not in capfd.readouterr().err


def test_markers_says_how_wide_to_print_each_image(tmp_path):
    # A print dialog sets an image's width; the PNG holds a white quiet zone of one cell round the 6-cell square.
    import io

    import cv2

    from tasks.hardware import cli

    out = io.StringIO()
    assert cli.main(["markers", "--out", str(tmp_path), "--px", "600"], stdout=out) == 0
    width = cv2.imread(str(tmp_path / "marker_0.png")).shape[1]
    assert width == 800
    assert f"marker_0.png {8 * width / 600:.1f} cm wide" in out.getvalue()
    assert f"at 20 cm ({20 * width / 600:.1f} cm wide)" in out.getvalue()


def test_battery_on_a_damaged_clock_says_so(tmp_path, capsys):
    # It printed "0.0 min since the start": the hobbyist would take the batteries for fresh ones.
    from tasks.hardware import cli

    (tmp_path / "battery.json").write_text("{")
    assert cli.main(["battery", "--run", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {tmp_path / 'battery.json'}: not a battery clock") and err.count("\n") == 1
    assert (tmp_path / "battery.json").read_text() == "{"
    assert cli.main(["battery", "--run", str(tmp_path), "--swapped"]) == 0  # the way out it names
    assert "0.0 min of robot time since the last swap" in capsys.readouterr().out
    for damaged in ('{"robot_s": -5}', '{"robot_s": NaN}'):  # a clock that cannot be one, not -0.1 min
        (tmp_path / "battery.json").write_text(damaged)
        assert cli.main(["battery", "--run", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert "not a battery clock" in err and "robot_s: expected seconds >= 0" in err and err.count("\n") == 1, err


def test_battery_run_naming_a_file(tmp_path, capsys):
    from tasks.hardware import cli

    (tmp_path / "run").write_text("")
    for extra in ([], ["--swapped"]):
        assert cli.main(["battery", "--run", str(tmp_path / "run"), *extra]) == 2
        assert capsys.readouterr().err == f"error: --run {tmp_path / 'run'}: is a file, not a run folder (imitq train --out)\n"


@pytest.mark.parametrize("hidden, argv, says", [
    ("lirc", ["send", "stop", "--robot", "lirc:///var/run/lirc/lircd"], "needs the Python package lirc"),
    ("serial", ["send", "stop", "--robot", "serial:///dev/ttyUSB0"], "needs the Python package pyserial"),
    ("cv2", ["calibrate-field", "--camera", "0", "--out", "field.json"], "needs the Python package opencv-python"),
    ("cv2", ["markers", "--out", "markers"], "needs the Python package opencv-python"),
])
def test_a_missing_optional_package_is_one_line(tmp_path, hidden, argv, says):
    # Each backend imports its package lazily; without it the command names the package, exit 2, no traceback.
    import subprocess
    import sys

    code = (f"import sys; sys.modules[{hidden!r}] = None\n"
            "from tasks.hardware.cli import main\n"
            f"sys.exit(main({argv!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=tmp_path,
                         env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], out.stderr


@pytest.mark.parametrize("world", [["--tracker", "overhead:0?calib=field.json"],
                                   ["--perception", "camera:0?calib=calib.json"]])
def test_the_learner_without_opencv_names_it(tmp_path, world):
    import subprocess
    import sys

    code = ("import sys; sys.modules['cv2'] = None\n"
            "from imitq.cli import main\n"
            f"sys.exit(main(['evaluate', '--policy', 'handcoded', '--robot', 'dry:', *{world!r}]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=tmp_path,
                         env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs the Python package opencv-python-headless" in lines[0], out.stderr


@pytest.mark.parametrize("param, says", [
    ("fall_tilt=-5", "--tracker: fall_tilt: expected degrees in (0, 90)"),
    ("marker_size=0", "--tracker: marker_size: expected metres > 0"),
    ("marker_height=-0.3", "--tracker: marker_height: expected metres in (0, 1]"),
    ("marker_height=20", "--tracker: marker_height: expected metres in (0, 1]"),
    ("marker_offset=5", "--tracker: marker_offset: expected metres in [-0.3, 0.3], got 5.0"),
    ("marker_offset=nan", "--tracker: marker_offset: expected metres in [-0.3, 0.3], got nan"),
    ("fall_frames=0", "--tracker: fall_frames: expected a whole number >= 1"),
])
def test_a_bad_tracker_value_is_named_as_typed_before_the_camera_opens(tmp_path, param, says):
    # The spec's key (fall_tilt), not the Python keyword (fall_tilt_deg); camera 57 is not there, and is not opened.
    from tasks.hardware.tracker import open_tracker

    calib = _field_json(tmp_path)
    with pytest.raises(ConfigError) as e:
        open_tracker(f"overhead:57?calib={calib}&{param}")
    assert str(e.value).startswith(says), e.value


def test_the_two_calibration_files_swapped_are_named_for_what_they_are(tmp_path):
    # field.json and calib.json lie side by side; the wrong one in --tracker or --perception says which it is.
    import json

    from tasks.hardware.tracker import load_field_calibration
    from tasks.perception.camera import CameraConfigError
    from tasks.perception.real import load_calibration

    head = tmp_path / "calib.json"
    head.write_text(json.dumps({"image_size": [640, 480],
                                "camera_matrix": [[520.0, 0, 320], [0, 520.0, 240], [0, 0, 1]]}))
    with pytest.raises(ConfigError, match="is a head camera's calibration .*calibrate-field"):
        load_field_calibration(head)
    with pytest.raises(CameraConfigError, match="is the overhead camera's field calibration .*real calibrate"):
        load_calibration(_field_json(tmp_path))


@pytest.mark.parametrize("corners, says", [
    ("179,186 14210,186 1421,1014 179,1014", "corner(s) [2] lie outside the 1600x1200 frame"),
    ("179,186 1421,186 179,1014 1421,1014", "do not go round the field in order"),
])
def test_clicked_corners_that_cannot_be_the_field_are_refused(tmp_path, corners, says):
    # A typo in one number, or two corners swapped: the homography would fit them exactly (rms 0.0 mm) and be wrong.
    from tasks.hardware.tracker import calibrate_from_corners, parse_corners

    with pytest.raises(ConfigError) as e:
        calibrate_from_corners(parse_corners(corners), (1600, 1200))
    assert str(e.value).startswith("--corners: ") and says in str(e.value)
    assert calibrate_from_corners(parse_corners("179,186 1421,186 1421,1014 179,1014"), (1600, 1200)).rms_m < 1e-9
    # The same corners clicked in mirror order (a webcam that mirrors its image) are a rectangle still.
    calibrate_from_corners(parse_corners("1421,186 179,186 179,1014 1421,1014"), (1600, 1200))


def test_a_head_calibration_of_another_aspect_ratio_is_one_line_at_the_first_frame(tmp_path):
    # Found only when the first frame arrives (inside env.step): a tasks.hardware ConfigError naming the file, exit 2,
    # not a bare CameraConfigError's traceback from imitq.
    import json

    import numpy as np

    from tasks.hardware.errors import exit_status
    from tasks.perception.real import CameraSource
    from tests.hw_frames import FrameList

    calib = tmp_path / "wide.json"
    calib.write_text(json.dumps({"image_size": [640, 360],
                                 "camera_matrix": [[300.0, 0, 320], [0, 300.0, 180], [0, 0, 1]]}))
    source = CameraSource("frames.avi", calib, capture=lambda device: FrameList([np.zeros((240, 320, 3), np.uint8)] * 100))
    with pytest.raises(ConfigError, match=f"calibration file {calib} for camera 'frames.avi': .*aspect ratio") as e:
        source.measure()
    assert exit_status(e.value) == 2


def test_a_stream_that_stalls_is_one_line(capfd):
    # An MJPEG server that sends 30 frames and then nothing, its connection open (a camera on a hung Wi-Fi link):
    # the tracker's own line is all the user sees, without OpenCV's "Stream timeout triggered" warning before it.
    import socket
    import threading
    import time

    import cv2
    import numpy as np

    from tasks.hardware.errors import DeviceLostError
    from tasks.hardware.tracker import FrameReader, open_capture

    jpeg = cv2.imencode(".jpg", np.full((120, 160, 3), 90, np.uint8))[1].tobytes()
    server = socket.create_server(("127.0.0.1", 0))
    done = threading.Event()

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            conn.recv(4096)
            conn.sendall(b"HTTP/1.0 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=f\r\n\r\n")
            for _ in range(30):
                conn.sendall(b"--f\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(jpeg) + jpeg
                             + b"\r\n")
            done.wait(20)

    threading.Thread(target=serve, daemon=True).start()
    url = f"http://127.0.0.1:{server.getsockname()[1]}/overhead.mjpg"
    try:
        cap = open_capture(url, timeout_s=1.0)
        reader = FrameReader(cap, live=False, name=f"camera {url!r}", read_attempts=2)
        t0 = time.monotonic()
        with pytest.raises(DeviceLostError, match="the stream stopped"):
            for _ in range(40):
                reader.next()
        assert time.monotonic() - t0 < 10
        cap.release()
    finally:
        done.set()
        server.close()
    assert "WARN" not in capfd.readouterr().err


def test_markers_smaller_than_a_pixel_per_cell_are_refused(tmp_path, capsys):
    from tasks.hardware import cli

    assert cli.main(["markers", "--out", str(tmp_path / "m"), "--px", "5"]) == 2
    err = capsys.readouterr().err
    assert "--px: expected at least 6 pixels" in err and "Traceback" not in err and not (tmp_path / "m").exists()


@pytest.mark.parametrize("out", ["folder", "missing/parent/file.json"])
def test_calibrate_field_out_that_cannot_be_written_names_the_option(tmp_path, capsys, out):
    import cv2
    import numpy as np

    from tasks.hardware import cli

    (tmp_path / "folder").mkdir()
    (tmp_path / "missing").write_text("a file where the folder should be")
    image = tmp_path / "snap.png"
    cv2.imwrite(str(image), np.zeros((120, 160, 3), np.uint8))
    assert cli.main(["calibrate-field", "--camera", str(image), "--out", str(tmp_path / out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: --out {tmp_path / out}: ") and err.count("\n") == 1, err


def test_a_stop_that_cannot_be_sent_is_one_line_telling_to_use_the_remote(caplog):
    # The bridge unplugged while the robot walks: the STOP that fails is one line, not two chained tracebacks.
    import logging

    from tasks.hardware.errors import DeviceLostError
    from tasks.hardware.executor import ActionExecutor
    from tasks.hardware.transmitters import Transmitter

    class Unplugged(Transmitter):
        url = "serial:///dev/ttyUSB0"

        def _send(self, code: int) -> None:
            raise DeviceLostError(f"{self.url}: link lost and 3 reconnects failed")

        def close(self) -> None:
            pass

    ex = ActionExecutor(Unplugged(), watchdog_s=None, keepalive_s=None)
    with caplog.at_level(logging.ERROR, logger="tasks.hardware.executor"):
        ex.close()  # its last STOP fails the same way
    [record] = [r for r in caplog.records if r.levelno >= logging.ERROR]
    assert record.exc_info is None
    assert record.getMessage() == ("could not send STOP through serial:///dev/ttyUSB0: serial:///dev/ttyUSB0: link lost "
                                   "and 3 reconnects failed; the robot may still be moving: stop it with its remote")


def test_calibrate_field_without_camera_at_warns_of_the_parallax(tmp_path, caplog):
    # The README's command has --camera-at; left out, the head marker's height goes uncorrected without a word.
    import logging

    import cv2

    from tasks.hardware import cli
    from tests.hw_frames import draw

    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), draw())
    with caplog.at_level(logging.WARNING, logger="tasks.hardware.cli"):
        assert cli.main(["calibrate-field", "--camera", str(image), "--out", str(tmp_path / "field.json")]) == 0
    assert any("no --camera-at" in r.getMessage() for r in caplog.records)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="tasks.hardware.cli"):
        assert cli.main(["calibrate-field", "--camera", str(image), "--out", str(tmp_path / "field.json"),
                         "--camera-at", "0,0,4"]) == 0
    assert not caplog.records


def test_calibrate_field_on_a_snapshot_that_is_not_there(tmp_path, capfd):
    # A snapshot is a file the operator names: a wrong path is bad input (2), not a lost device (3).
    from tasks.hardware import cli

    missing = tmp_path / "snapshot.png"
    assert cli.main(["calibrate-field", "--camera", str(missing), "--out", str(tmp_path / "field.json")]) == 2
    assert capfd.readouterr().err == f"error: --camera {missing}: no such image file\n"
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a png")
    assert cli.main(["calibrate-field", "--camera", str(broken), "--out", str(tmp_path / "field.json")]) == 2
    assert "not an image OpenCV can read" in capfd.readouterr().err
    assert not (tmp_path / "field.json").exists()


def test_a_camera_source_that_is_a_file_or_folder_opencv_cannot_read_is_bad_input(tmp_path, capfd):
    # Not a hardware fault (3): the operator named a file that is no image or video (a script, notes) or a folder.
    import json

    from tasks.hardware import cli
    from tasks.perception.real import main as head_camera

    script = tmp_path / "SOMEFILE.py"
    script.write_text("print('not a video')\n")
    out = tmp_path / "field.json"
    for source, says in ((script, "not an image or video file OpenCV can read"),
                         (tmp_path, "is a folder, not an image or video file")):
        assert cli.main(["calibrate-field", "--camera", str(source), "--out", str(out)]) == 2
        assert capfd.readouterr().err == f"error: camera {str(source)!r}: {says}\n"
    assert not out.exists()
    calib = tmp_path / "calib.json"
    calib.write_text(json.dumps({"image_size": [640, 480],
                                 "camera_matrix": [[520.0, 0, 320], [0, 520.0, 240], [0, 0, 1]]}))
    assert head_camera(["measure", "--camera", str(script), "--calib", str(calib), "--frames", "1"]) == 2
    assert capfd.readouterr().err == f"error: camera {str(script)!r}: not an image or video file OpenCV can read\n"


def test_calibrate_field_on_a_video_file_that_is_not_there_is_bad_input(tmp_path, capsys):
    from tasks.hardware import cli

    nope = tmp_path / "nope.mp4"
    assert cli.main(["calibrate-field", "--camera", str(nope), "--out", str(tmp_path / "field.json")]) == 2
    assert capsys.readouterr().err.startswith(f"error: camera {str(nope)!r}: no such file")
    assert not (tmp_path / "field.json").exists()


def test_calibrate_field_refuses_a_camera_position_in_centimetres(tmp_path, capsys):
    from tasks.hardware import cli

    out = tmp_path / "field.json"
    for typed in ("0,0,250", "0,-350,2.4", "0,0,inf", "0,0,nan", "0,0", "0,0,x",
                  "0,0,0.2", "0,0,0.8"):  # the last two at or just above the head marker (0.36 m)
        assert cli.main(["calibrate-field", "--camera", str(tmp_path / "s.png"), "--out", str(out),
                         "--camera-at", typed]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: --camera-at: ") and "metres" in err and err.count("\n") == 1, err
    assert not out.exists()


def test_the_emulator_takes_a_variation_as_every_command_does(tmp_path, capsys):
    # A preset's name and a JSON file, as `imitq` and `tasks.behaviors` take them, and an inline object; a misspelled
    # preset is one line that lists the presets, before any simulation is built.
    from tasks.hardware import cli
    from tasks.variation import PRESETS, Variation

    assert cli.variation_arg("realistic") == PRESETS["realistic"][0]
    path = tmp_path / "gap.json"
    path.write_text('{"preset": "friction", "actuator_strength": 0.1}')
    assert cli.variation_arg(str(path)) == Variation.coerce({**PRESETS["friction"][0].__dict__,
                                                             "actuator_strength": 0.1})
    assert cli.variation_arg(' {"friction": 0.2}') == Variation(friction=0.2)
    assert cli.main(["emulator", "--variation", "realstic"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--variation: unknown variation preset 'realstic'" in err and "realistic" in err
    assert cli.main(["emulator", "--variation", '{"friction": ']) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--variation: not a JSON object of Variation fields" in err
    assert cli.main(["emulator", "--variation", str(tmp_path)]) == 2  # a folder: not taken for a preset's name
    err = capsys.readouterr().err
    assert err.startswith(f"error: --variation: variation {str(tmp_path)!r} is a folder, not a variation file; expected "
                          "one of ['actuators', ") and err.count("\n") == 1, err


def test_the_usage_names_the_command_as_typed(capsys):
    from tasks.hardware import cli

    assert cli.main(["--help"]) == 0 and capsys.readouterr().out.startswith("usage: imitq hardware ")
    assert cli.main(["--help"], prog="python -m tasks.hardware") == 0
    assert capsys.readouterr().out.startswith("usage: python -m tasks.hardware ")


def test_the_command_line_emulator_s_head_camera_can_be_rehearsed_with_its_calibration(tmp_path):
    """`emulator --cameras ... --head-calib FILE`: the head camera's stream and its lens, for `--perception camera:`."""
    import json
    import re
    import subprocess
    import sys

    calib = tmp_path / "head_cam.json"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    emulator = subprocess.Popen([sys.executable, "-m", "tasks.hardware", "emulator", "--cameras", "127.0.0.1:0",
                                 "--head-calib", str(calib)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                text=True, env=env)
    try:
        said = ""
        while "the head camera is" not in said:
            line = emulator.stderr.readline()
            assert line, f"the emulator ended: {said}"
            said += line
        [url] = re.findall(r"--perception camera:(\S+)\?calib=" + re.escape(str(calib)), said)
        measured = subprocess.run([sys.executable, "-m", "tasks.perception.real", "measure", "--camera", url,
                                   "--calib", str(calib), "--frames", "1"], capture_output=True, text=True,
                                  timeout=60, env=env)
    finally:
        emulator.terminate()
        emulator.wait(timeout=20)
        emulator.stderr.close()
    assert measured.returncode == 0, measured.stderr
    m = json.loads(measured.stdout.splitlines()[-1])
    # the robot at the scoring test's start: the ball ahead, the opponent goal's posts either side of its axis
    assert m["ball_ego"] is not None and m["ball_ego"][0] > 0
    (lx, ly), (rx, ry) = m["left_post_ego"], m["right_post_ego"]
    assert lx > 1 and rx > 1 and ly > 0 > ry
