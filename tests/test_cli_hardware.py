"""The imitq CLI turns robot errors into a clear message and a non-zero exit, not a traceback."""

import subprocess
import sys


def test_lost_serial_device_exits_with_a_clear_error(tmp_path):
    out = subprocess.run([sys.executable, "-m", "imitq.cli", "evaluate", "--policy", "handcoded",
                          "--robot", f"serial://{tmp_path}/ttyNOPE"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 3
    assert "imitq: hardware error:" in out.stderr and "ttyNOPE" in out.stderr
    assert "Traceback" not in out.stderr


def _imitq(*args: str):
    return subprocess.run([sys.executable, "-m", "imitq.cli", *args], capture_output=True, text=True, timeout=120)


def test_an_unknown_url_scheme_is_bad_input_in_one_line():
    out = _imitq("evaluate", "--policy", "handcoded", "--robot", "ftp://nowhere")
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("imitq: error:") and "ftp" in lines[0], out.stderr


def test_world_options_are_checked_in_one_line_before_anything_runs(tmp_path):
    bad_file = tmp_path / "gap.json"
    bad_file.write_text('{"friction": "lots"}')
    cases = [
        (("evaluate", "--policy", "handcoded", "--perception", "lidar"), "--perception: expected one of"),
        (("evaluate", "--policy", "handcoded", "--variation", "moon"), "--variation:"),
        (("evaluate", "--policy", "handcoded", "--variation", str(bad_file)), "friction"),
        (("evaluate", "--policy", "handcoded", "--tracker", "overhead:0"), "--tracker measures a real robot"),
        (("train", "--setup", "i", "--robot", "dry:", "--variation", "ball", "--out", str(tmp_path / "r")),
         "--variation changes the simulated physics"),
        (("evaluate", "--policy", "handcoded", "--start-pose", "somewhere"),
         "--start-pose: expected one of given, unknown, got 'somewhere'"),
        (("evaluate", "--policy", "handcoded", "--start-pose", "unknown"), "needs a world model"),
        (("train", "--setup", "i", "--robot", "dry:", "--start-pose", "unknown", "--out", str(tmp_path / "s")),
         "--start-pose is the simulation's"),
    ]
    for args, message in cases:
        out = _imitq(*args)
        lines = out.stderr.strip().splitlines()
        assert out.returncode == 2 and len(lines) == 1 and message in lines[0], (args, out.stderr)


def test_an_unknown_start_pose_reaches_the_simulated_envs_and_is_recorded(tmp_path):
    import json

    # Noisy measurements hold a belief as the camera does, without rendering: a quick world model to start unknown.
    runs = {}
    for start in ("unknown", "given"):
        out = _imitq("train", "--setup", "i", "--trials", "1", "--variation", "measurement_noise", "--start-pose", start,
                     "--out", str(tmp_path / start), "--quiet")
        assert out.returncode == 0, out.stderr
        runs[start] = json.loads((tmp_path / start / "config.json").read_text())["env_kwargs"]
    assert runs["unknown"]["start_pose"] == "unknown"
    assert "start_pose" not in runs["given"] and runs["given"]["variation"] == runs["unknown"]["variation"]


def test_the_success_window_is_the_papers_for_the_robot_and_for_the_simulation(tmp_path):
    import json

    from imitq.config import ROBOT_SUCCESS_WINDOW, SUCCESS_WINDOW

    # No trial runs (--trials 0): the run folder records the window its success rates would use; a given one wins.
    cases = {"robot": (("--robot", "dry:"), ROBOT_SUCCESS_WINDOW), "sim": ((), SUCCESS_WINDOW),
             "given": (("--robot", "dry:", "--window", "7"), 7)}
    for name, (extra, window) in cases.items():
        out = _imitq("train", "--setup", "i", "--trials", "0", "--out", str(tmp_path / name), "--quiet", *extra)
        assert out.returncode == 0, out.stderr
        assert json.loads((tmp_path / name / "config.json").read_text())["window"] == window, name
        assert f"over the last {window} scoring episodes" in out.stdout
    assert (SUCCESS_WINDOW, ROBOT_SUCCESS_WINDOW) == (50, 20)  # the paper, §7
    # --resume without --window continues with the folder's window, whatever the default for its --robot would be.
    out = _imitq("train", "--setup", "i", "--trials", "0", "--out", str(tmp_path / "given"), "--quiet", "--robot",
                 "dry:", "--resume")
    assert out.returncode == 0 and "over the last 7 scoring episodes" in out.stdout, out.stderr
    out = _imitq("train", "--setup", "i", "--trials", "0", "--out", str(tmp_path / "given"), "--quiet", "--robot",
                 "dry:", "--resume", "--window", "20")
    assert out.returncode == 2 and "differs in window (7 in the folder, 20 asked)" in out.stderr, out.stderr
    # A robot's run does not go on in the simulation because --robot was forgotten (nor the reverse).
    out = _imitq("train", "--setup", "i", "--trials", "0", "--out", str(tmp_path / "robot"), "--quiet", "--resume")
    assert out.returncode == 2 and out.stderr.endswith(
        "differs in robot (True in the folder, False asked): this run is on a robot; give --robot URL again\n"), out.stderr
    out = _imitq("train", "--setup", "i", "--trials", "0", "--out", str(tmp_path / "sim"), "--quiet", "--resume",
                 "--robot", "dry:")
    assert out.returncode == 2 and out.stderr.endswith(
        "differs in robot (False in the folder, True asked): this run is in the simulation; leave out --robot\n"), \
        out.stderr
    assert out.stderr.count("\n") == 1, out.stderr
