"""The keyboard teacher: keys to actions, quit, and the emergency stop at any time."""

from __future__ import annotations

import io
import os
import threading
import time

import pytest

from tasks.hardware.errors import EmergencyStop, OperatorQuit
from tasks.hardware.executor import ActionExecutor
from tasks.hardware.perception import Measurement
from tasks.hardware.robot_env import RobotEnv
from tasks.hardware.teleop import KeyboardTeacher
from tasks.hardware.transmitters import DryTransmitter


def test_keys_map_to_the_four_actions_in_order():
    out = io.StringIO()
    teacher = KeyboardTeacher(io.StringIO("wsda\nxWwq"), out)
    assert [teacher(None) for _ in range(4)] == [0, 1, 2, 3]
    assert teacher(None) == 0  # x and W are refused with a message, then w
    assert "unknown key 'x'" in out.getvalue() and "unknown key 'W' (caps lock?)" in out.getvalue()
    with pytest.raises(OperatorQuit, match="quit"):
        teacher(None)


@pytest.mark.parametrize("keys", ["\x1b[A", "\x1b[D", "\x1bOA", "\x1b[1;5C", "\x1bw", "\x1b[A\x1b[B\x1bOD\x1b[15~"])
def test_escape_sequences_move_nothing(keys):
    """An arrow key arrives as ESC [ A one character at a time: its A (or a function key's ~) is no key."""
    out = io.StringIO()
    teacher = KeyboardTeacher(io.StringIO(keys + "s"), out)
    assert teacher(None) == 1  # the first key after the sequences
    assert "unknown key" not in out.getvalue()


def test_end_of_input_inside_an_escape_sequence_quits():
    teacher = KeyboardTeacher(io.StringIO("\x1b["), io.StringIO())
    with pytest.raises(OperatorQuit, match="end of input"):
        teacher(None)


def test_end_of_input_quits():
    teacher = KeyboardTeacher(io.StringIO(""), io.StringIO())
    with pytest.raises(OperatorQuit, match="end of input"):
        teacher(None)


@pytest.fixture(autouse=True)
def _close_streams():
    streams.clear()
    yield
    for stream in streams:
        stream.close()  # the reader thread has seen end of input by now (the test closed the write end)


streams: list = []


def _pipe_teacher(**kw):
    r, w = os.pipe()
    stream = os.fdopen(r, "r", buffering=1)
    streams.append(stream)
    return KeyboardTeacher(stream, io.StringIO(), **kw), w


def test_space_while_waiting_stops_and_raises():
    stops = []
    teacher, w = _pipe_teacher(on_emergency=lambda: stops.append(time.monotonic()))
    threading.Timer(0.1, os.write, (w, b" ")).start()
    with pytest.raises(EmergencyStop):
        teacher(None)
    assert len(stops) == 1
    os.close(w)


def test_space_during_an_action_stops_the_robot_at_once():
    tx = DryTransmitter()
    ex = ActionExecutor(tx, hold_s=5.0, watchdog_s=None, handle_signals=False)

    class World:
        def reset(self, task, episode):
            pass

        def measure(self):
            return Measurement(robot_pose=(-0.6, 0.0, 0.0), ball_xy=(0.3, 0.1), outcome="none")

        def close(self):
            pass

    env = RobotEnv(ex, World())
    teacher, w = _pipe_teacher()  # the default handler: emergency_stop_all()
    try:
        ts = env.reset()
        os.write(w, b"w")
        action = teacher(ts.observation["state"])
        threading.Timer(0.2, os.write, (w, b" ")).start()  # pressed while walking forward
        t0 = time.monotonic()
        ts = env.step(action)
        assert time.monotonic() - t0 < 2.0, "the 5 s hold was cut short"
        assert ts.last() and env.outcome == "aborted" and tx.sent[1:3] == ["walk_forward", "stop"]
        assert teacher.emergencies == 1
        # That stop ended the episode; it is not replayed at the next prompt.
        ts = env.reset()
        teacher.reset()
        os.write(w, b"d")
        assert teacher(ts.observation["state"]) == 2
    finally:
        env.close()
        os.close(w)


def test_console_and_teacher_share_one_terminal():
    from tasks.hardware.perception import OperatorConsole

    stops = []
    teacher, w = _pipe_teacher(on_emergency=lambda: stops.append(1))
    console = OperatorConsole(teacher._in, io.StringIO())
    try:
        os.write(w, b"w")
        assert teacher(None) == 0
        # The pose and ball lines hold spaces: typed for the console they are text, not emergency stops.
        threading.Timer(0.1, os.write, (w, b"-0.6 0 90\n0.3 0.1\n\n")).start()
        m = console.measure()
        assert m.ball_xy == (0.3, 0.1) and m.robot_pose[0] == -0.6 and m.outcome == "none"
        assert stops == []
        os.write(w, b"d")
        assert teacher(None) == 2
    finally:
        teacher.close()
        os.close(w)


def test_the_reset_prompt_and_the_teacher_share_one_terminal():
    from tasks.hardware.sources import ResetPrompt

    stops = []
    teacher, w = _pipe_teacher(on_emergency=lambda: stops.append(1))
    prompt = ResetPrompt(teacher._in, io.StringIO())
    try:
        os.write(w, b"w")
        assert teacher(None) == 0
        # "ready " then Enter at the prompt: the space is text, and the Enter reaches the prompt, not the teacher
        threading.Timer(0.1, os.write, (w, b"ready \n")).start()
        done = threading.Thread(target=prompt.reset, args=("training", 0), daemon=True)
        done.start()
        done.join(5.0)
        assert not done.is_alive() and stops == []
        os.write(w, b"d")
        assert teacher(None) == 2
    finally:
        teacher.close()
        os.close(w)


def test_a_closed_teacher_leaves_later_keys_alone():
    stops = []
    teacher, w = _pipe_teacher(on_emergency=lambda: stops.append(1))
    os.write(w, b"w")
    assert teacher(None) == 0
    teacher.close()
    os.write(w, b" ")  # typed after the teacher closed: not an emergency stop of whatever runs next
    teacher._reader.join(2.0)
    os.close(w)
    assert stops == [] and not teacher._reader.is_alive()


def test_a_stop_during_an_action_never_reaches_the_next_prompt():
    # The handler still runs when the controller, its action aborted, is already at the next prompt.
    handling = threading.Event()

    def slow_handler():
        handling.set()
        time.sleep(0.3)

    teacher, w = _pipe_teacher(on_emergency=slow_handler)
    os.write(w, b" ")  # no prompt waits: an action is running
    assert handling.wait(2.0)
    os.write(w, b"d")
    try:
        assert teacher(None) == 2 and teacher.emergencies == 1
    finally:
        os.close(w)
