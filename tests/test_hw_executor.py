"""The action executor: timing, and STOP on every way out (exception, Ctrl-C, SIGTERM, watchdog, emergency stop)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tasks.hardware import ir
from tasks.hardware.emulator import Emulator, PtyServer, TcpServer
from tasks.hardware.errors import EmergencyStop, TransmitterError, WatchdogStop
from tasks.hardware.executor import ActionExecutor, emergency_stop_all
from tasks.hardware.transmitters import DryTransmitter, SerialTransmitter, open_transmitter
from tests.test_hw_transmitters import FakeBridge

REPO = Path(__file__).resolve().parent.parent


class FakeTime:
    """A monotonic clock that only moves when slept on."""

    def __init__(self) -> None:
        self.now = 0.0
        self.sleeps: list[float] = []

    def clock(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        assert dt >= 0
        self.sleeps.append(dt)
        self.now += dt


def _executor(speedup: float = 1.0, **kw):
    t = FakeTime()
    tx = DryTransmitter(clock=t.clock)
    ex = ActionExecutor(tx, speedup=speedup, clock=t.clock, sleep=t.sleep, watchdog_s=None, handle_signals=False,
                        **kw)
    return t, tx, ex


@pytest.mark.parametrize("action, command", [(0, "walk_forward"), (1, "walk_backward"), (2, "turn_right"),
                                             (3, "turn_left")])
def test_action_is_command_held_then_stop_then_pause(action, command):
    t, tx, ex = _executor()
    ex.execute(action)
    assert tx.sent == [command, "stop"]
    assert tx.times[0] == 0.0
    assert tx.times[1] == pytest.approx(3.2, abs=1e-9)
    assert t.now == pytest.approx(3.6, abs=1e-9)
    assert ex.moving is None and ex.actions_done == 1
    ex.close()


def test_speedup_divides_the_timing():
    t, tx, ex = _executor(speedup=8.0)
    ex.execute(0)
    ex.execute(2)
    assert tx.sent == ["walk_forward", "stop", "turn_right", "stop"]
    assert tx.times[1] - tx.times[0] == pytest.approx(0.4)
    assert t.now == pytest.approx(2 * 3.6 / 8)
    ex.close()


def test_repeat_option_resends_during_the_hold():
    t, tx, ex = _executor(repeat_every_s=1.0)
    ex.execute(3)
    assert tx.sent == ["turn_left"] * 4 + ["stop"]
    assert tx.times == pytest.approx([0.0, 1.0, 2.0, 3.0, 3.2])
    ex.close()


# 1.0, np.float64(2.0): the simulation refuses them (tasks.actions.check_action), so the robot does too: a policy
# moved onto the robot meets the rule it was trained under; np.array([1]) as well.
@pytest.mark.parametrize("bad", [4, -1, 1.5, "0", None, True, 1.0, np.float64(2.0), np.array([1])])
def test_bad_actions_are_refused_before_anything_is_sent(bad):
    _, tx, ex = _executor()
    with pytest.raises(ValueError, match=r"^action must be an int in \[0, 4\)"):
        ex.execute(bad)
    assert tx.sent == []
    ex.close()


@pytest.mark.parametrize("kw, field", [({"hold_s": 0}, "hold_s"), ({"speedup": -1}, "speedup"),
                                       ({"pause_s": -0.1}, "pause_s"), ({"repeat_every_s": 0}, "repeat_every_s"),
                                       ({"watchdog_s": 0}, "watchdog_s")])
def test_bad_configuration(kw, field):
    with pytest.raises(ValueError, match=field):
        ActionExecutor(DryTransmitter(), handle_signals=False, **kw)


@pytest.mark.parametrize("error", [RuntimeError("controller bug"), KeyboardInterrupt()])
def test_stop_is_sent_when_the_hold_is_interrupted(error):
    tx = DryTransmitter()

    def sleep(dt: float) -> None:
        raise error

    ex = ActionExecutor(tx, sleep=sleep, watchdog_s=None, handle_signals=False)
    with pytest.raises(type(error)):
        ex.execute(0)
    assert tx.sent == ["walk_forward", "stop"]
    ex.close()


def test_stop_is_sent_when_the_command_itself_fails():
    class FlakyTx(DryTransmitter):
        def _send(self, code: int) -> None:
            if code != ir.COMMANDS["stop"]:
                raise TransmitterError("no acknowledgement")
            super()._send(code)

    tx = FlakyTx()
    ex = ActionExecutor(tx, watchdog_s=None, handle_signals=False)
    with pytest.raises(TransmitterError):
        ex.execute(1)
    assert tx.sent == ["stop"]  # the failing walk_backward may have reached the robot: STOP anyway
    ex.close()


def test_close_sends_a_last_stop_and_refuses_actions():
    _, tx, ex = _executor()
    ex.close()
    assert tx.sent == ["stop"]
    with pytest.raises(RuntimeError, match="closed"):
        ex.execute(0)


def test_watchdog_stops_a_robot_whose_controller_hangs():
    tx = DryTransmitter()
    calls = {"n": 0}

    def sleep(dt: float) -> None:
        calls["n"] += 1
        time.sleep(1.0 if calls["n"] == 1 else dt)  # the controller hangs for 1.0 s in the middle of a hold

    # Generous margins: on a loaded 2-core CI machine a thread can wake 100+ ms late.
    ex = ActionExecutor(tx, hold_s=1.6, pause_s=0.0, watchdog_s=0.3, sleep=sleep, handle_signals=False)
    t0 = time.monotonic()
    with pytest.raises(WatchdogStop):  # when the controller wakes up, it learns its action was cut short
        ex.execute(0)
    assert tx.sent == ["walk_forward", "stop", "stop"]  # the watchdog's STOP, then the one on the way out
    assert ex.watchdog_trips == 1
    assert 0.25 < tx.times[1] - t0 < 0.95, "the watchdog fired before the controller woke up"
    calls["n"] = 1  # no more hanging: the next action runs normally
    ex.execute(1)
    assert tx.sent[-2:] == ["walk_backward", "stop"] and ex.watchdog_trips == 1
    ex.close()


def test_watchdog_stays_quiet_while_the_controller_ticks():
    tx = DryTransmitter()
    ex = ActionExecutor(tx, hold_s=0.6, pause_s=0.1, watchdog_s=0.5, handle_signals=False)
    ex.execute(2)
    time.sleep(0.8)  # idle and stopped: nothing to guard
    assert tx.sent == ["turn_right", "stop"] and ex.watchdog_trips == 0
    ex.close()


def test_a_slow_stop_on_the_link_is_no_stall():
    """A STOP that takes longer than the watchdog's limit to go out (a serial retry, a slow lircd) holds the action
    thread without a tick; the watchdog must not take that for a hung controller and abort the finished action."""
    class SlowStopTx(DryTransmitter):
        def _send(self, code: int) -> None:
            if code == ir.COMMANDS["stop"]:
                time.sleep(0.8)
            super()._send(code)

    tx = SlowStopTx()
    ex = ActionExecutor(tx, hold_s=0.3, pause_s=0.5, watchdog_s=0.3, handle_signals=False)
    ex.execute(0)
    assert tx.sent == ["walk_forward", "stop"] and ex.watchdog_trips == 0 and ex.actions_done == 1
    ex.close()


class DeafBridge:
    """The IR bridge on a pty that stops answering when `drop()` is called (a hung or unpowered bridge): each try of a
    request then times out, and STOP, being idempotent, is tried `retries + 1` times."""

    def __init__(self) -> None:
        self.deaf = threading.Event()
        self.fake = FakeBridge(self._script)

    def _script(self, line: str) -> str | None:
        if self.deaf.is_set():
            return None
        return "PONG robosapien-ir-bridge 2" if line == "PING" else f"OK {line.split()[1]}"

    def open(self) -> SerialTransmitter:
        return SerialTransmitter(self.fake.path, timeout=0.3, retries=2, retry_delay=0.02, boot_wait=0.5)

    def drop(self) -> None:
        self.deaf.set()

    def stops_after_drop(self) -> int | None:
        return self.fake.lines.count("SEND 8E")  # nothing answered before the drop sent STOP

    def close(self) -> None:
        self.fake.close()


class StoppedEmulator:
    """The emulator on a loopback port (the Wi-Fi bridge) whose server is stopped: the socket drops, every reconnect is
    refused, and STOP is given up after `retries` tries of `retries` reconnects each."""

    def __init__(self) -> None:
        self.server = TcpServer(Emulator(backend=None, speedup=1.0)).start()

    def open(self) -> SerialTransmitter:
        return open_transmitter(f"{self.server.url}?timeout=0.3&retries=2&retry_delay=0.15&boot_wait=0.5")

    def drop(self) -> None:
        self.server.stop()

    def stops_after_drop(self) -> int | None:
        return None  # nothing reaches a stopped server

    def close(self) -> None:
        self.server.stop()


STOP_BUDGET_S = 0.9  # both links above: 3 tries of 0.3 s, or 2 x 2 reconnects 0.15 s apart (measured 0.9 s)


@pytest.mark.parametrize("link", [DeafBridge, StoppedEmulator])
@pytest.mark.parametrize("repeat_every_s", [None, 0.4], ids=["stop-at-the-end-fails", "a-repeat-fails"])
def test_a_lost_link_is_one_error_after_the_transmitters_retries_not_a_watchdog_trip(link, repeat_every_s):
    """The link drops 0.5 s into a 1 s hold. The controller's next send fails (the STOP that ends the hold, or the
    repeat at 0.8 s), and its STOP is retried by the transmitter for longer than `watchdog_s`: the controller is busy,
    not stalled. One STOP from the action thread, one at close; no watchdog trip; the error after one retry budget."""
    wire = link()
    tx = wire.open()
    controller = threading.current_thread()
    stops: list[tuple[threading.Thread, float]] = []
    send = tx.send

    def spy(command: str | int) -> None:
        if command == ir.STOP:
            stops.append((threading.current_thread(), time.monotonic()))
        send(command)

    tx.send = spy
    ex = ActionExecutor(tx, hold_s=1.0, pause_s=0.0, repeat_every_s=repeat_every_s, watchdog_s=0.3, keepalive_s=None,
                        handle_signals=False)
    lost: list[float] = []
    timer = threading.Timer(0.5, lambda: (lost.append(time.monotonic()), wire.drop()))
    try:
        timer.start()
        with pytest.raises(TransmitterError) as error:
            ex.execute(0)
        failed_at = time.monotonic()
        assert not isinstance(error.value, WatchdogStop)
        assert [t for t, _ in stops] == [controller], stops
        time.sleep(0.5)  # more than watchdog_s with nobody ticking: still no STOP from the watchdog
        assert len(stops) == 1 and ex.watchdog_trips == 0
        ex.close()
        closed_at = time.monotonic()
    finally:
        timer.join()
        ex.close()
        tx.close()
        wire.close()
    assert [t for t, _ in stops] == [controller, controller]  # the action's STOP, and the last one at close
    assert ex.watchdog_trips == 0
    if (wire_stops := wire.stops_after_drop()) is not None:
        assert wire_stops == 2 * (tx.retries + 1)
    # The controller's send after the loss: the hold's STOP at 1.0 s, or the repeat at 0.8 s and its 0.3 s time-out.
    lead = 0.5 if repeat_every_s is None else 0.6
    assert failed_at - lost[0] < lead + 1.5 * STOP_BUDGET_S, "the error came after a second retry budget"
    assert closed_at - failed_at < 0.5 + 1.5 * STOP_BUDGET_S, "close waited for a watchdog STOP"


def test_watchdog_stops_a_robot_whose_controller_hangs_after_a_slow_frame():
    """A repeat that takes longer than `watchdog_s` to go out is no stall, but a controller that hangs after it is."""
    slow_done = threading.Event()

    class SlowRepeatTx(DryTransmitter):
        def _send(self, code: int) -> None:
            if code == ir.COMMANDS["walk_forward"] and len(self.sent) == 1:
                time.sleep(0.6)  # the first repeat: a slow link
                slow_done.set()
            super()._send(code)

    tx = SlowRepeatTx()
    hung = threading.Event()

    def sleep(dt: float) -> None:
        if slow_done.is_set() and not hung.is_set():
            hung.set()
            time.sleep(1.2)  # soon after the slow repeat went out, the controller hangs
        time.sleep(dt)

    ex = ActionExecutor(tx, hold_s=1.6, pause_s=0.0, repeat_every_s=0.5, watchdog_s=0.3, sleep=sleep,
                        keepalive_s=None, handle_signals=False)
    with pytest.raises(WatchdogStop):
        ex.execute(0)
    # walk, the slow repeat (at 0.5 s, out at 1.1 s), the one due at 1.0 s at once, then the hang: the watchdog's STOP
    assert tx.sent == ["walk_forward"] * 3 + ["stop", "stop"] and ex.watchdog_trips == 1
    ex.close()


def test_a_controller_waiting_behind_a_failing_emergency_stop_is_no_stall():
    """The link drops; the operator's emergency STOP (another thread) spends the transmitter's retries, and the
    controller's STOP on the way out waits for it and then spends its own: two STOPs, no watchdog STOP between."""
    wire = DeafBridge()
    tx = wire.open()
    ex = ActionExecutor(tx, hold_s=3.0, pause_s=0.0, watchdog_s=0.3, keepalive_s=None, handle_signals=False)
    operator = threading.Timer(0.5, ex.emergency_stop)
    try:
        threading.Timer(0.3, wire.drop).start()
        operator.start()
        with pytest.raises(EmergencyStop) as stopped:
            ex.execute(0)
        assert not isinstance(stopped.value, WatchdogStop)
        operator.join()
        assert wire.stops_after_drop() == 2 * (tx.retries + 1) and ex.watchdog_trips == 0
    finally:
        operator.join()
        ex.close()
        tx.close()
        wire.close()


def test_the_watchdog_tries_stop_again_while_a_hung_controllers_robot_walks():
    """The watchdog's own STOP fails (the link came back a moment later): the controller still hangs, so the watchdog
    tries again after another `watchdog_s`, rather than leave the robot walking."""
    class FirstStopLostTx(DryTransmitter):
        lost = 0

        def _send(self, code: int) -> None:
            if code == ir.COMMANDS["stop"] and not self.lost:
                self.lost += 1
                raise TransmitterError("link lost")
            super()._send(code)

    tx = FirstStopLostTx()
    hung = threading.Event()

    def sleep(dt: float) -> None:
        if not hung.is_set():
            hung.set()
            time.sleep(1.5)  # the controller hangs at the start of the hold
        time.sleep(dt)

    ex = ActionExecutor(tx, hold_s=1.6, pause_s=0.0, watchdog_s=0.3, sleep=sleep, keepalive_s=None,
                        handle_signals=False)
    with pytest.raises(WatchdogStop):
        ex.execute(0)
    # The watchdog's STOP that failed, its second that went out, the controller's on the way out.
    assert tx.lost == 1 and tx.sent == ["walk_forward", "stop", "stop"] and ex.watchdog_trips == 2
    ex.close()


def test_no_move_goes_out_after_an_emergency_stop_in_the_last_slice_of_a_wait():
    t = FakeTime()

    def sleep(dt: float) -> None:
        t.sleep(dt)
        if t.now >= 1.0 and not ex.emergency:  # the operator's stop lands in the slice that ends at the first repeat
            ex.emergency_stop()

    tx = DryTransmitter(clock=t.clock)
    ex = ActionExecutor(tx, repeat_every_s=1.0, clock=t.clock, sleep=sleep, watchdog_s=None, handle_signals=False)
    with pytest.raises(EmergencyStop):
        ex.execute(0)
    assert tx.sent == ["walk_forward", "stop", "stop"]  # the emergency's STOP and the one on the way out: no repeat
    ex.close()


def test_a_late_emergency_thread_cannot_stop_the_next_action(monkeypatch):
    """The emergency's STOP goes out with its flag: the operator's thread, however late it runs on after setting the
    flag (here its log call takes 0.3 s), cannot land that STOP inside the action started after clearing it."""
    import tasks.hardware.executor as executor

    logged = threading.Event()

    def slow_warning(*args, **kwargs):
        time.sleep(0.3)
        logged.set()

    monkeypatch.setattr(executor.log, "warning", slow_warning)
    tx = DryTransmitter()
    ex = ActionExecutor(tx, hold_s=5.0, pause_s=0.0, watchdog_s=None, handle_signals=False)
    operator = threading.Thread(target=ex.emergency_stop)
    threading.Timer(0.1, operator.start).start()
    with pytest.raises(EmergencyStop):
        ex.execute(0)
    ex.clear_emergency()
    ex.hold_s = 1.0  # generous: the log call ends 0.3 s into it, even on a loaded machine
    ex.execute(1)  # starts while the operator's thread is still in its log call
    assert logged.is_set()
    operator.join()
    assert tx.sent[-2:] == ["walk_backward", "stop"], tx.sent
    ex.close()


def test_emergency_stop_from_another_thread():
    tx = DryTransmitter()
    ex = ActionExecutor(tx, hold_s=5.0, watchdog_s=None, handle_signals=False)
    timer = threading.Timer(0.2, emergency_stop_all)
    timer.start()
    t0 = time.monotonic()
    with pytest.raises(EmergencyStop):
        ex.execute(0)
    assert time.monotonic() - t0 < 2.0
    assert tx.sent[0] == "walk_forward" and tx.sent[1:] and set(tx.sent[1:]) == {"stop"}
    n = len(tx.sent)
    with pytest.raises(EmergencyStop, match="clear it"):
        ex.execute(0)
    assert len(tx.sent) == n  # nothing sent while the emergency stop is active
    ex.clear_emergency()
    ex.hold_s, ex.pause_s = 0.05, 0.0
    ex.execute(0)
    assert tx.sent[-2:] == ["walk_forward", "stop"]
    ex.close()


_CHILD = textwrap.dedent("""
    import sys
    from tasks.hardware.executor import ActionExecutor
    from tasks.hardware.transmitters import open_transmitter

    tx = open_transmitter(sys.argv[1])
    ex = ActionExecutor(tx, hold_s=float(sys.argv[2]), pause_s=0.0, watchdog_s=None)
    print("ready", flush=True)
    ex.execute(0)
    print("done", flush=True)
    import time
    time.sleep(60)  # idle: a SIGTERM now must still send STOP on the way out
""")


@pytest.mark.parametrize("when, signum", [("holding", signal.SIGTERM), ("idle", signal.SIGTERM),
                                          ("holding", signal.SIGHUP)])  # SIGHUP: the ssh connection dropped
def test_a_stop_signal_sends_stop_on_the_wire(when, signum):
    emulator = Emulator(backend=None, speedup=1.0)  # the wire recorder; no simulation needed
    with PtyServer(emulator) as server:
        hold = "4.5" if when == "holding" else "0.1"  # within the bridge's failsafe, which refuses longer holds
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        child = subprocess.Popen([sys.executable, "-c", _CHILD, f"serial://{server.path}", hold],
                                 stdout=subprocess.PIPE, text=True, env=env, cwd=REPO)
        try:
            expect = "ready" if when == "holding" else "done"
            while child.stdout.readline().strip() != expect:
                assert child.poll() is None, "the child died early"
            deadline = time.monotonic() + 10
            while "SEND 86" not in emulator.received and time.monotonic() < deadline:
                time.sleep(0.01)
            child.send_signal(signum)
            assert child.wait(timeout=15) == 128 + signum
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
            child.stdout.close()
    sends = [line for line in emulator.received if line.startswith("SEND")]
    # Walk, STOP as the action ends (normally or by the signal), and STOP again on the way out (harmless).
    assert sends[:2] == ["SEND 86", "SEND 8E"] and set(sends[2:]) <= {"SEND 8E"}
