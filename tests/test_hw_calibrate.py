"""Calibration (operator-guided, atomic JSON, validated on load) and the hardware CLI."""

from __future__ import annotations

import io
import json
import logging
import re

import pytest

from tasks.hardware.calibrate import SCHEMA, load_calibration, run_calibration, write_calibration
from tasks.hardware.cli import main
from tasks.hardware.errors import CalibrationError, OperatorQuit
from tasks.hardware.executor import ACTIONS, ActionExecutor
from tasks.hardware.transmitters import DryTransmitter


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        self.now += dt


MEASURED = {"walk_forward": [(0.12, 0.01, 2.0), (0.14, -0.01, 0.0)],
            "walk_backward": [(-0.08, 0.0, -1.0), (-0.10, 0.02, 1.0)],
            "turn_right": [(0.01, -0.02, -30.0), (0.0, 0.0, -34.0)],
            "turn_left": [(0.0, 0.02, 31.0), (0.01, 0.0, 29.0)]}


def _answers(bad_first: bool = True) -> str:
    lines = []
    for action in ACTIONS:
        for dx, dy, dyaw in MEASURED[action]:
            lines.append("")  # robot placed
            if bad_first:
                lines.append("0.1 0.2")  # two numbers: asked again
                bad_first = False
            lines.append(f"{dx} {dy} {dyaw}")
    return "\n".join(lines) + "\n"


def _executor():
    clock = Clock()
    tx = DryTransmitter(clock=clock)
    return tx, ActionExecutor(tx, clock=clock, sleep=clock.sleep, watchdog_s=None, handle_signals=False)


def test_calibration_runs_each_action_and_averages(tmp_path):
    tx, ex = _executor()
    out = io.StringIO()
    calib = run_calibration(ex, repeats=2, input=io.StringIO(_answers()), output=out, robot="dry:")
    ex.close()
    assert tx.sent[:-1] == [c for a in ACTIONS for c in (a, "stop", a, "stop")]
    assert "expected three numbers" in out.getvalue()
    path = write_calibration(tmp_path / "calib.json", calib)
    means = load_calibration(path)
    assert set(means) == set(ACTIONS)
    assert means["walk_forward"] == pytest.approx({"dx": 0.13, "dy": 0.0, "dyaw": 1.0})
    assert means["turn_right"]["dyaw"] == pytest.approx(-32.0)
    assert [p.name for p in tmp_path.iterdir()] == ["calib.json"]  # no temporary file left behind
    data = json.loads(path.read_text())
    assert data["schema"] == SCHEMA and data["units"]["dyaw"] == "deg"
    assert data["primitives"]["walk_forward"]["std"]["dx"] == pytest.approx(0.0141421, rel=1e-4)


def test_operator_can_quit():
    _, ex = _executor()
    with pytest.raises(OperatorQuit):
        run_calibration(ex, repeats=1, input=io.StringIO("\nq\n"), output=io.StringIO())
    ex.close()


def _valid(tmp_path):
    _, ex = _executor()
    calib = run_calibration(ex, repeats=2, input=io.StringIO(_answers(False)), output=io.StringIO())
    ex.close()
    return calib


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(schema="v0"), "schema"),
    (lambda d: d["primitives"].pop("turn_left"), "missing ['turn_left']"),
    (lambda d: d["primitives"]["walk_forward"]["samples"][1].update(dx="far"), "samples[1].dx"),
    (lambda d: d["primitives"]["walk_forward"]["samples"].clear(), "walk_forward.samples"),
    (lambda d: d["primitives"]["turn_right"]["mean"].update(dyaw=-10.0), "turn_right.mean.dyaw"),
    (lambda d: d["primitives"]["turn_right"]["std"].pop("dx"), "turn_right.std"),
    (lambda d: d["units"].update(dyaw="rad"), "units"),
])
def test_bad_calibration_files_name_file_and_field(tmp_path, edit, message):
    data = _valid(tmp_path)
    edit(data)
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match=str(path)) as err:
        load_calibration(path)
    assert message in str(err.value)
    with pytest.raises(CalibrationError):
        write_calibration(tmp_path / "other.json", data)  # never written invalid
    assert not (tmp_path / "other.json").exists()


def test_unreadable_calibration_files(tmp_path):
    with pytest.raises(CalibrationError, match="not found"):
        load_calibration(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        load_calibration(tmp_path / "bad.json")


def test_cli_calibrate(tmp_path):
    out = io.StringIO()
    path = tmp_path / "sub" / "calib.json"
    rc = main(["calibrate", "--robot", "dry:", "--out", str(path), "--repeats", "2", "--speedup", "1000"],
              stdin=io.StringIO(_answers()), stdout=out)
    assert rc == 0 and f"wrote {path}" in out.getvalue()
    assert load_calibration(path)["walk_backward"]["dx"] == pytest.approx(-0.09)


def test_cli_calibrate_checks_its_out_file_before_the_robot_walks(tmp_path, capsys):
    stdin = io.StringIO(_answers())
    assert main(["calibrate", "--robot", "dry:", "--out", str(tmp_path), "--repeats", "2", "--speedup", "1000"],
                stdin=stdin, stdout=io.StringIO()) == 2
    assert f"error: --out {tmp_path}: is a folder; give a file name" in capsys.readouterr().err
    assert stdin.tell() == 0  # no measurement was asked for


def test_cli_ctrl_c_is_the_operators_stop(tmp_path, capsys):
    class CtrlC(io.StringIO):  # the operator presses Ctrl-C at the first measurement prompt
        def readline(self, *args):
            raise KeyboardInterrupt

    out = tmp_path / "calib.json"
    assert main(["calibrate", "--robot", "dry:", "--out", str(out), "--repeats", "2", "--speedup", "1000"],
                stdin=CtrlC(), stdout=io.StringIO()) == 1
    assert capsys.readouterr().err.strip().splitlines() == ["stopped: interrupted"] and not out.exists()


def test_cli_a_port_in_use_is_one_line(capsys):
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["emulator", "--listen", f"127.0.0.1:{port}"], stdout=io.StringIO()) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "in use" in err[0], err


def test_cli_send_and_codes():
    out = io.StringIO()
    assert main(["send", "walk_forward", "--robot", "dry:"], stdout=out) == 0
    assert "sent walk_forward (0x86)" in out.getvalue()
    out = io.StringIO()
    assert main(["send", "0xEF", "--robot", "dry:"], stdout=out) == 0
    assert "sent noop (0xef)" in out.getvalue()
    out = io.StringIO()
    assert main(["codes"], stdout=out) == 0
    assert "stop           0x8e  30.00 ms" in out.getvalue()


@pytest.mark.parametrize("argv, rc, message", [
    (["send", "moonwalk", "--robot", "dry:"], 2, "unknown RoboSapien command 'moonwalk'"),
    (["send", "0x7F", "--robot", "dry:"], 2, "outside the RoboSapien range"),
    (["send", "stop", "--robot", "ftp://nowhere"], 2, "scheme: expected one of serial, socket"),
    (["send", "stop", "--robot", "serial:///dev/ttyNOPE"], 3, "hardware error: serial:///dev/ttyNOPE: cannot open"),
    (["send", "stop", "--robot", "lirc-dev:///dev/lircNOPE"], 3, "cannot open the LIRC device"),
    (["send", "stop", "--robot", "serial:///dev/x?baud=7"], 2, "'baud'"),
    (["calibrate", "--robot", "dry:", "--out", "x.json", "--repeats", "0"], 2, "--repeats"),
    (["emulator", "--speedup", "-2"], 2, "--speedup"),
    (["emulator", "--fov", "40"], 2, "--fov applies to --perception ego"),
    (["emulator", "--gait", "no-such-gait.json"], 2, "--gait: no-such-gait.json: no such file"),
    (["dance"], 2, "invalid choice"),
])
def test_cli_errors(capsys, argv, rc, message):
    assert main(argv, stdout=io.StringIO()) == rc
    assert message in capsys.readouterr().err


def test_a_quit_calibration_keeps_its_samples_and_the_same_command_continues(tmp_path, capsys, caplog):
    caplog.set_level(logging.INFO, logger="tasks.hardware.transmitters")
    path = tmp_path / "calib.json"
    partial = tmp_path / "calib.json.partial"
    argv = ["calibrate", "--robot", "dry:", "--out", str(path), "--repeats", "2", "--speedup", "1000"]
    lines = _answers(False).splitlines()
    # Three measurements (walk_forward twice, walk_backward once), then the operator quits at the next placement.
    assert main(argv, stdin=io.StringIO("\n".join(lines[:6] + ["q"]) + "\n"), stdout=io.StringIO()) != 0
    assert not path.exists()
    sent = [r.getMessage() for r in caplog.records if r.getMessage().startswith("dry: would send")]
    assert sent[0].startswith("dry: would send wake_up"), sent  # a sleeping robot would ignore the actions
    kept = json.loads(partial.read_text())["samples"]
    assert [len(kept[a]) for a in ACTIONS] == [2, 1, 0, 0]
    assert kept["walk_backward"][0] == pytest.approx(dict(zip(("dx", "dy", "dyaw"), MEASURED["walk_backward"][0], strict=True)))
    # The same command asks only for the five measurements missing, and the result is the whole calibration's.
    out = io.StringIO()
    assert main(argv, stdin=io.StringIO("\n".join(lines[6:]) + "\n"), stdout=out) == 0
    assert "continuing from" in out.getvalue() and "3 of 8 measurements already taken" in out.getvalue()
    assert out.getvalue().count("put the robot on the start mark") == 5
    assert load_calibration(path)["walk_backward"]["dx"] == pytest.approx(-0.09)
    assert not partial.exists()


def test_a_calibration_in_progress_of_another_timing_or_damaged_is_refused_by_name(tmp_path, capsys):
    path = tmp_path / "calib.json"
    partial = tmp_path / "calib.json.partial"
    argv = ["calibrate", "--robot", "dry:", "--out", str(path), "--repeats", "2", "--speedup", "1000"]
    partial.write_text(json.dumps({"schema": "robosapien-calibration-partial/1", "hold_s": 2.0, "pause_s": 0.4,
                                   "samples": {}}))
    stdin = io.StringIO(_answers(False))
    assert main(argv, stdin=stdin, stdout=io.StringIO()) == 2
    err = capsys.readouterr().err
    assert f"{partial}: hold_s" in err and "remove the file to start again" in err and err.count("\n") == 1, err
    assert stdin.tell() == 0  # the robot did not walk
    partial.write_text(json.dumps({"schema": "robosapien-calibration-partial/1", "hold_s": 3.2, "pause_s": 0.4,
                                   "samples": {"walk_forward": [{"dx": "far", "dy": 0, "dyaw": 0}]}}))
    assert main(argv, stdin=io.StringIO(_answers(False)), stdout=io.StringIO()) == 2
    assert f"{partial}: samples.walk_forward[0].dx" in capsys.readouterr().err


def test_a_calibration_in_progress_continues_only_on_its_robot_and_takes_the_repeats_asked(tmp_path):
    progress = tmp_path / "calib.json.partial"
    lines = _answers(False).splitlines()  # per action and repetition: placed, then the displacement
    tx, ex = _executor()
    rehearsal = "serial:///dev/pts/3"  # the emulator's; the real robot comes next on another URL
    with pytest.raises(OperatorQuit):  # walk_forward measured twice, then quit
        run_calibration(ex, repeats=2, input=io.StringIO("\n".join(lines[:4] + ["q"]) + "\n"), output=io.StringIO(),
                        robot=rehearsal, progress=progress)
    sent = list(tx.sent)
    with pytest.raises(CalibrationError, match=r"calib\.json\.partial: robot: its samples were taken through "
                                               r"'serial:///dev/pts/3', this run drives 'serial:///dev/ttyUSB0'"):
        run_calibration(ex, repeats=2, input=io.StringIO(_answers(False)), output=io.StringIO(),
                        robot="serial:///dev/ttyUSB0", progress=progress)
    assert tx.sent == sent  # refused before anything moved
    # The message's way on for the same robot on a renamed port: the file's "robot" set to the new URL continues it.
    moved = tmp_path / "moved.json.partial"
    moved.write_text(progress.read_text().replace(rehearsal, "serial:///dev/ttyUSB1"))
    renamed = run_calibration(ex, repeats=2, input=io.StringIO("\n".join(lines[4:]) + "\n"), output=io.StringIO(),
                              robot="serial:///dev/ttyUSB1", progress=moved)
    assert [len(renamed["primitives"][a]["samples"]) for a in ACTIONS] == [2, 2, 2, 2]  # the 2 kept + those typed
    # On its own robot with one repetition asked: walk_forward's first sample, the other actions measured once each.
    once = [lines[k] for a in range(1, 4) for k in (4 * a, 4 * a + 1)]
    calib = run_calibration(ex, repeats=1, input=io.StringIO("\n".join(once) + "\n"), output=io.StringIO(),
                            robot=rehearsal, progress=progress)
    ex.close()
    assert [len(calib["primitives"][a]["samples"]) for a in ACTIONS] == [1, 1, 1, 1]
    assert calib["primitives"]["walk_forward"]["mean"]["dx"] == pytest.approx(MEASURED["walk_forward"][0][0])
    assert calib["primitives"]["turn_left"]["mean"]["dyaw"] == pytest.approx(MEASURED["turn_left"][0][2])


HUGE = "1" * 400  # an int JSON reads, which no float holds


def _write_with(tmp_path, data, old: str, new: str):
    """`data` written as JSON with the text `old` replaced by `new` (a number json.dumps would not write)."""
    path = tmp_path / "calib.json"
    text = json.dumps(data)
    assert old in text
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("edit, message", [
    # Beyond what a primitive moves the 35 cm toy (10-20 cm, 20-40 deg): the world model predicted NaN from them.
    (lambda d: d["primitives"]["walk_forward"]["mean"].update(dx=1e300),
     "primitives.walk_forward.mean.dx: expected a number in [-1, 1] m (a primitive moves the robot 10-20 cm), "
     "got 1e+300"),
    (lambda d: d["primitives"]["walk_forward"]["samples"][0].update(dx=1e6), "samples[0].dx: expected a number in [-1, 1] m"),
    (lambda d: d["primitives"]["turn_left"]["samples"][1].update(dyaw=181.0),
     "turn_left.samples[1].dyaw: expected a number in [-180, 180] deg (a half turn either way), got 181.0"),
    (lambda d: d["primitives"]["turn_left"]["std"].update(dy=2.5),
     "turn_left.std.dy: a spread must be <= 2 m (the width of [-1, 1]), got 2.5"),
])
def test_calibration_values_beyond_any_primitive_are_refused_by_name(tmp_path, edit, message):
    from tasks.hardware.calibrate import load_odometry

    data = _valid(tmp_path)
    edit(data)
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(data))
    for load in (load_calibration, load_odometry):
        with pytest.raises(CalibrationError, match="calib.json") as err:
            load(path)
        assert message in str(err.value) and "\n" not in str(err.value), err.value


def test_the_displacement_bounds_themselves_are_accepted(tmp_path):
    from tasks.hardware.calibrate import MAX_DISPLACEMENT, build_calibration

    edge = {k: -b for k, b in MAX_DISPLACEMENT.items()}
    # each primitive's two extremes, and a third sample half-way along its own motion, so that the mean moves the
    # robot the primitive's way (a mean that does not is refused: tests/test_sim2real.py)
    motion = {"walk_forward": ("dx", 1), "walk_backward": ("dx", -1), "turn_right": ("dyaw", -1), "turn_left": ("dyaw", 1)}
    samples = {}
    for a, (key, sign) in motion.items():
        third = {k: 0.0 for k in edge} | {key: sign * 0.5 * MAX_DISPLACEMENT[key]}
        samples[a] = [dict(edge), {k: -v for k, v in edge.items()}, third]
    calib = build_calibration(samples)
    means = load_calibration(write_calibration(tmp_path / "calib.json", calib))  # a spread of about 1 m, 180 deg
    assert means["turn_left"] == pytest.approx({"dx": 0.0, "dy": 0.0, "dyaw": 30.0})


@pytest.mark.parametrize("where, message", [
    ("samples", "primitives.walk_forward.samples[0].dx: expected a number in [-1, 1] m"),
    ("mean", "primitives.walk_forward.mean.dx: expected a number in [-1, 1] m"),
    ("std", "primitives.walk_forward.std.dx: a spread must be <= 2 m"),
])
def test_a_huge_integer_in_a_calibration_file_is_refused_by_its_bound(tmp_path, where, message):
    data = _valid(tmp_path)
    entry = data["primitives"]["walk_forward"]
    (entry["samples"][0] if where == "samples" else entry[where]).update(dx=12345)
    path = _write_with(tmp_path, data, "12345", HUGE)
    with pytest.raises(CalibrationError, match=re.escape(message) + ".*, got 1111") as err:
        load_calibration(path)
    assert "\n" not in str(err.value)


def test_a_binary_or_huge_calibration_file_is_one_line(tmp_path):
    (tmp_path / "binary.json").write_bytes(b"\xff\xfe")
    with pytest.raises(CalibrationError, match=r"binary\.json: cannot read the calibration file: 'utf-8' codec can't "
                                               r"decode byte 0xff"):
        load_calibration(tmp_path / "binary.json")
    (tmp_path / "digits.json").write_text('{"schema": ' + "1" * 5000 + "}")
    with pytest.raises(CalibrationError, match=r"digits\.json: not valid JSON: Exceeds the limit \(4300 digits\)"):
        load_calibration(tmp_path / "digits.json")


@pytest.mark.parametrize("content, message", [
    (b"\xff\xfe", "cannot read the calibration file: 'utf-8' codec can't decode byte 0xff"),
    (None, "primitives.walk_forward.mean.dx: expected a number in [-1, 1] m"),
])
def test_imitq_odometry_of_a_bad_calibration_file_exits_2_in_one_line(tmp_path, capsys, content, message):
    from imitq.cli import main as imitq_main

    path = tmp_path / "calib.json"
    if content is None:
        data = _valid(tmp_path)
        data["primitives"]["walk_forward"]["mean"].update(dx=12345)
        path = _write_with(tmp_path, data, "12345", HUGE)
    else:
        path.write_bytes(content)
    assert imitq_main(["evaluate", "--policy", "handcoded", "--perception", "camera", "--odometry", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--odometry: {path}: {message}" in err and "Traceback" not in err, err


def test_a_measurement_beyond_any_primitive_is_asked_again():
    _, ex = _executor()
    out = io.StringIO()
    answers = _answers(False).replace("0.12 0.01 2.0", "12 1 2")  # centimetres typed for metres, then metres
    answers = answers.replace("\n12 1 2\n", "\n12 1 2\n0.12 0.01 2.0\n", 1)
    calib = run_calibration(ex, repeats=2, input=io.StringIO(answers), output=out)
    ex.close()
    assert "measured.dx: expected a number in [-1, 1] m (a primitive moves the robot 10-20 cm), got 12.0" in out.getvalue()
    assert calib["primitives"]["walk_forward"]["samples"][0] == pytest.approx({"dx": 0.12, "dy": 0.01, "dyaw": 2.0})


def test_a_typed_measurement_the_wrong_way_is_asked_again():
    # A walk back typed with a forward sign had been kept, and the calibration then refused at the end, when the file
    # could not be written; each sample is checked as it is typed.
    _, ex = _executor()
    out = io.StringIO()
    answers = _answers(False).replace("\n-0.08 0.0 -1.0\n", "\n0.08 0.0 -1.0\n-0.08 0.0 -1.0\n", 1)
    calib = run_calibration(ex, repeats=2, input=io.StringIO(answers), output=out)
    ex.close()
    assert ("dx: walk_backward must move the robot backward by at least 0.03 m, got 0.08 (a sign typed wrong?)"
            in out.getvalue())
    assert calib["primitives"]["walk_backward"]["samples"][0] == pytest.approx({"dx": -0.08, "dy": 0.0, "dyaw": -1.0})


def test_a_tracked_displacement_beyond_any_primitive_is_not_counted():
    from tasks.hardware.perception import Measurement

    class Poses:  # the robot is carried 1.5 m during the first walk; each pose is read once, in this order
        name = "overhead:test"

        def __init__(self) -> None:
            self.poses = [(0.0, 0.0, 0.0), (1.5, 0.0, 0.0), (1.5, 0.0, 0.0), (1.62, 0.0, 0.0), (1.52, 0.0, 0.0),
                          (1.52, 0.0, -0.5), (1.52, 0.0, 0.0)]

        def measure(self) -> Measurement:
            return Measurement(robot_pose=self.poses.pop(0), fallen=False)

    _, ex = _executor()
    out, poses = io.StringIO(), Poses()
    calib = run_calibration(ex, repeats=1, input=io.StringIO(""), output=out, pose_source=poses)
    ex.close()
    assert "more than 1 m, farther than a primitive moves the robot: not counted" in out.getvalue()
    assert calib["primitives"]["walk_forward"]["samples"] == [pytest.approx({"dx": 0.12, "dy": 0.0, "dyaw": 0.0})]
    assert not poses.poses
