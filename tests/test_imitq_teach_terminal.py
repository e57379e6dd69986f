"""`imitq teach --teacher keyboard` gives the user's terminal back as it found it, whatever ends the command."""

from __future__ import annotations

import os
import pty
import subprocess
import sys
import termios
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="a pseudo-terminal is POSIX")


def test_a_robot_that_cannot_be_opened_leaves_the_terminal_in_its_normal_mode(tmp_path: Path):
    # The keyboard teacher puts the terminal into cbreak mode (no echo, no line editing); a --robot that fails to open
    # must not leave it there, or the user's shell is left typing blind.
    master, slave = pty.openpty()
    try:
        before = termios.tcgetattr(slave)
        assert before[3] & termios.ECHO and before[3] & termios.ICANON
        r = subprocess.run([sys.executable, "-m", "imitq.cli", "teach", "--teacher", "keyboard", "--episodes", "1",
                            "--robot", f"serial://{tmp_path / 'no-such-device'}", "--out", str(tmp_path / "teacher")],
                           stdin=slave, capture_output=True, text=True, timeout=120,
                           env={**os.environ, "MUJOCO_GL": "egl"})
        after = termios.tcgetattr(slave)
    finally:
        os.close(slave)
        os.close(master)
    assert r.returncode == 3, r.stderr  # a hardware fault: the device is missing
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert after[3] & termios.ECHO, "echo left off"
    assert after[3] & termios.ICANON, "line mode left off"
    assert not (tmp_path / "teacher").exists()
