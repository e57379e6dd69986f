"""python -m tasks.hardware's command line: options spelled out, seeds argparse checks, a reader that goes away."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tasks.hardware import cli

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("argv, says", [(["emulator", "--see", "1"], "unrecognized arguments: --see 1"),
                                        (["calibrate", "--rob", "dry:", "--out", "c.json"],
                                         "the following arguments are required: --robot"),
                                        (["battery", "--r", "logs/x"], "the following arguments are required: --run")])
def test_an_abbreviated_option_is_refused(argv, says, capsys, tmp_path, monkeypatch):
    # A prefix would stand for the option it begins (--see for --seed), and silently for another once one is added.
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv, stdin=io.StringIO("q\n")) == 2  # taken for --robot, calibrate would prompt: q quits it
    err = capsys.readouterr().err
    assert f"error: {says} (see " in err and err.count("\n") == 1 and "Traceback" not in err, err  # one line
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("seed", ["-1", str(2**32)])
def test_an_emulator_seed_numpy_would_refuse_is_argparses_line(seed, capsys):
    assert cli.main(["emulator", "--seed", seed]) == 2
    err = capsys.readouterr().err
    assert f"error: argument --seed: expected a whole number in [0, 4294967295], got '{seed}'" in err


@pytest.mark.parametrize("tolerance", ["1.5", "1", "0", "-0.2", "nan", "x"])
def test_an_emulator_hold_tolerance_out_of_range_is_argparses_line_naming_the_option(tolerance, capsys):
    assert cli.main(["emulator", "--hold-tolerance", tolerance]) == 2
    err = capsys.readouterr().err
    assert f"error: argument --hold-tolerance: expected a number in (0, 1), got '{tolerance}'" in err, err
    assert err.count("\n") == 1


class _ClosedPipe(io.StringIO):
    def write(self, text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")


def test_a_reader_that_goes_away_ends_the_command_quietly(capsys):
    assert cli.main(["codes"], stdout=_ClosedPipe()) == 1
    assert capsys.readouterr().err == ""


def test_codes_into_a_closed_pipe_says_nothing(tmp_path):
    # `python -m tasks.hardware codes | head -1`, with the reader gone before the first line is written.
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        done = subprocess.run([sys.executable, "-m", "tasks.hardware", "codes"], stdout=write_end, stderr=subprocess.PIPE,
                              cwd=ROOT, timeout=120, text=True)
    finally:
        os.close(write_end)
    assert (done.returncode, done.stderr) == (1, "")


def test_codes_into_head_exits_0_however_stdout_is_buffered():
    """`codes | head -1`: the table goes into the pipe in one write, so head finds it there and the status does not
    depend on which process runs first (written line by line, unbuffered, it was 1 about as often as 0)."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    line = f"{sys.executable} -m tasks.hardware codes | head -1 >/dev/null; echo ${{PIPESTATUS[0]}}"
    statuses = [subprocess.run(["bash", "-c", line], capture_output=True, text=True, cwd=ROOT, env=env,
                               timeout=120).stdout.strip() for _ in range(5)]
    assert statuses == ["0"] * 5


def test_a_broken_pipe_of_a_link_is_no_reader_gone(monkeypatch, capsys):
    # A socket's or a device's BrokenPipeError is a fault to report, not stdout's reader leaving.
    def link_breaks(stdout):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(cli, "_codes", link_breaks)
    assert cli.main(["codes"], stdout=io.StringIO()) == 2
    assert capsys.readouterr().err == "error: [Errno 32] Broken pipe\n"


def test_the_emulator_s_cameras_render_without_mujoco_gl_set(tmp_path):
    """On a machine without a display MuJoCo's default GL (GLFW) fails at the first frame with a traceback: the
    command line picks offscreen EGL, as imitq does, where MUJOCO_GL is not set."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.Popen([sys.executable, "-m", "tasks.hardware", "emulator", "--cameras", "127.0.0.1:0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT, env=env, text=True)
    try:
        lines = []
        for line in proc.stderr:  # the cameras' line comes once the first frames are rendered and served
            lines.append(line)
            if "cameras at" in line:
                break
    finally:
        proc.terminate()
        rest = proc.communicate(timeout=60)[1]
    err = "".join(lines) + rest
    assert "cameras at http://127.0.0.1:" in err and "Traceback" not in err, err
