"""Executing the four macro actions on the robot: command held 3.2 s, then STOP, then a 0.4 s pause.

Action order (the simulation's): 0 walk_forward, 1 walk_backward, 2 turn_right, 3 turn_left.

Does the toy need the command repeated while it is held? No: a RoboSapien keeps walking or turning after one frame
until another command arrives, so one frame starts the action and STOP ends it. `repeat_every_s` re-sends the command
during the hold for robots or IR paths that lose frames (the emulator accepts repeats).

Safety: STOP is sent on every way out of an action: the normal end, any exception (transmitter errors included),
Ctrl-C, SIGTERM (turned into SystemExit so `finally` runs; an idle executor sends STOP again at exit), the emergency
stop (`emergency_stop()`, or `emergency_stop_all()` from a key handler), and the watchdog: a thread that sends STOP
when the robot is moving and nobody has ticked for `watchdog_s` seconds (a hung or starved controller loop; a
transmitter hung inside a send holds the link, and the watchdog's STOP waits for it like any other). When the
controller wakes up, its action raises WatchdogStop (an EmergencyStop): the action was cut short. A controller that
is sending a frame or STOP (waiting for the link, or for the transmitter's retries on a lost one) is busy, not stalled;
once it has tried STOP, sent or failed, the watchdog leaves the robot to it: a failed STOP has raised to the controller
after the transmitter's retries, and a watchdog STOP would spend them again on the same dead link. A STOP from the
watchdog or the emergency stop ends the guard only if it went out, so a hung controller's robot gets another try.

Keep-alive: a RoboSapien left without a command for a few minutes goes to sleep and ignores movement until woken. The
same thread sends the no-op code (0xEF) when the robot is idle and nothing has been sent for `keepalive_s` (robot
seconds, 60 by default), so the robot stays awake while the operator resets between episodes; `wake()` (which
`make_robot_env` and the calibration call once the link is open) wakes a robot that fell asleep before the link opened.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import signal
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from types import TracebackType

from tasks import actions
from tasks.hardware import ir
from tasks.hardware.errors import EmergencyStop, HardwareError, WatchdogStop
from tasks.hardware.transmitters import Transmitter

log = logging.getLogger(__name__)

ACTIONS = actions.ACTION_NAMES
HOLD_S = actions.ACTION_DURATION  # the command is held this long (the simulation's gait primitive) ...
PAUSE_S = actions.PAUSE_DURATION  # ... then the robot stands
MACRO_ACTION_S = actions.MACRO_DURATION
KEEPALIVE_S = 60.0  # well inside the few idle minutes after which the robot sleeps (an assumption; see README)

_live: weakref.WeakSet[ActionExecutor] = weakref.WeakSet()


@atexit.register
def _stop_all_at_exit() -> None:
    # An idle executor the program forgot to close (or one left by SIGTERM/SystemExit) still sends a last STOP.
    for ex in list(_live):
        ex._at_exit()


def emergency_stop_all() -> int:
    """Emergency-stop every live executor in this process (for key handlers that know no executor); returns how many."""
    executors = list(_live)
    for ex in executors:
        ex.emergency_stop()
    return len(executors)


# The signals whose default action ends the process without running `finally` blocks, leaving the robot walking:
# SIGTERM (kill, systemd), SIGHUP (an ssh connection or terminal closed under a running command), SIGQUIT (Ctrl-\\).
# Ctrl-C's SIGINT is Python's KeyboardInterrupt already.
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


class Terminated(SystemExit):
    """Raised in the main thread by the handler of a `STOP_SIGNALS` signal, so that `finally` blocks (and STOP) run;
    its exit status is the shell's for that signal (128 + its number)."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated(128 + signum)


def install_signal_handlers() -> bool:
    """Turn each of `STOP_SIGNALS` into `Terminated` (a SystemExit) in the main thread, where its handler is still the
    default; returns False where that is impossible (not the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return False
    for signum in STOP_SIGNALS:
        if signal.getsignal(signum) in (signal.SIG_DFL, None):
            signal.signal(signum, _raise_terminated)
    return True


def action_name(action: object) -> str:
    """The command of an action index: the simulation's rule (`tasks.actions.check_action`), so that a policy that
    runs there runs here, and one refused here is refused there (a float such as 1.0, a bool, a 1-element array)."""
    return ACTIONS[actions.check_action(action)]


class ActionExecutor:
    """Runs macro actions through a transmitter with the paper's timing, and keeps the robot safe.

    Times are the robot's: `hold_s`, `pause_s` and `repeat_every_s` are divided by `speedup` on the wall clock (tests
    and the emulator run faster than the robot). `watchdog_s` is wall-clock time; None disables the watchdog.
    `keepalive_s` (robot time, None: off) is the longest the idle robot goes without a frame (see the module doc).
    `clock` and `sleep` are injectable (monotonic clock by default).
    """

    def __init__(self, transmitter: Transmitter, *, hold_s: float = HOLD_S, pause_s: float = PAUSE_S,
                 speedup: float = 1.0, repeat_every_s: float | None = None, watchdog_s: float | None = 1.0,
                 keepalive_s: float | None = KEEPALIVE_S, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep, handle_signals: bool = True) -> None:
        for field, value in (("hold_s", hold_s), ("speedup", speedup)):
            if not value > 0:
                raise ValueError(f"{field}: expected a positive number, got {value!r}")
        if not pause_s >= 0:
            raise ValueError(f"pause_s: expected a number >= 0, got {pause_s!r}")
        if repeat_every_s is None:  # the transmitter's, from its URL's repeat=
            repeat_every_s = getattr(transmitter, "repeat_every_s", None)
        if repeat_every_s is not None and not repeat_every_s > 0:
            raise ValueError(f"repeat_every_s: expected a positive number or None, got {repeat_every_s!r}")
        if watchdog_s is not None and not watchdog_s > 0:
            raise ValueError(f"watchdog_s: expected a positive number or None, got {watchdog_s!r}")
        if keepalive_s is not None and not keepalive_s > 0:
            raise ValueError(f"keepalive_s: expected a positive number or None, got {keepalive_s!r}")
        failsafe = getattr(transmitter, "failsafe_s", None)  # a bridge's own stop of a walk the host fell silent after
        if failsafe is not None and hold_s / speedup >= failsafe and (repeat_every_s is None
                                                                      or repeat_every_s / speedup >= failsafe):
            raise ValueError(f"hold_s: a {hold_s:g} s hold is cut short by the bridge's failsafe, which stops a walk "
                             f"after {failsafe:g} s without a request; give repeat_every_s below {failsafe:g} s")
        self.transmitter = transmitter
        self.hold_s, self.pause_s, self.speedup = hold_s, pause_s, speedup
        self.repeat_every_s, self.watchdog_s, self.keepalive_s = repeat_every_s, watchdog_s, keepalive_s
        self._clock, self._sleep = clock, sleep
        # Sleep in slices so that the emergency stop and the watchdog's heartbeat are seen promptly.
        self._slice = 0.05 if watchdog_s is None else min(0.05, watchdog_s / 4)
        self._keepalive_wall = None if keepalive_s is None else keepalive_s / speedup
        self._guard_period = min(x / 4 for x in (watchdog_s, self._keepalive_wall, 1.0) if x is not None)
        self._send_lock = threading.RLock()
        self._estop = threading.Event()
        self._tripped = threading.Event()
        self._closed = threading.Event()
        self._moving: str | None = None
        # A movement is out and STOP has not ended it: what the watchdog guards. Not `_moving`, which stays set after a
        # STOP that failed (the robot may still be moving, so raw commands and keep-alives wait for a STOP that works).
        self._guarded = False
        # Controller calls inside a send (waiting for the send lock, or in the transmitter's retries): no stall.
        self._busy = 0
        self._busy_lock = threading.Lock()
        self._last_tick = self._last_sent = clock()
        self.watchdog_trips = 0
        self.keepalives_sent = 0
        self.keepalive_errors = 0
        self.actions_done = 0
        self._watchdog: threading.Thread | None = None
        if watchdog_s is not None or keepalive_s is not None:
            self._watchdog = threading.Thread(target=self._watch, name="robosapien-watchdog", daemon=True)
            self._watchdog.start()
        if handle_signals:
            install_signal_handlers()
        _live.add(self)

    # -- heartbeat and safety -------------------------------------------------------------------------------------
    def tick(self) -> None:
        """Tell the watchdog the controller is alive."""
        self._last_tick = self._clock()

    @property
    def moving(self) -> str | None:
        """The command the robot is executing (sent, not yet stopped), or None."""
        return self._moving

    def _stalled(self) -> bool:
        return self.watchdog_s is not None and self._guarded and not self._busy \
            and self._clock() - self._last_tick > self.watchdog_s

    @contextlib.contextmanager
    def _sending(self) -> Iterator[None]:
        # Marks the controller busy on the link from before it waits for the send lock: a STOP or frame held up by a
        # lost link's retries (its own, or the emergency STOP's ahead of it) is no stall, however long they take.
        with self._busy_lock:
            self._busy += 1
        try:
            yield
        finally:
            self.tick()  # it returns to its loop now: the watchdog's clock starts again from here
            with self._busy_lock:
                self._busy -= 1

    def _watch(self) -> None:
        while not self._closed.wait(self._guard_period):
            if self._stalled():
                with self._send_lock:  # flag and STOP together (`emergency_stop` says why)
                    # Asked again under the lock: the controller may have been sending all along (`_sending`), or
                    # have tried STOP meanwhile.
                    if not self._stalled():
                        continue
                    log.error("watchdog: no tick for %.2f s while %s: sending STOP", self.watchdog_s, self._moving)
                    self.watchdog_trips += 1
                    self._tripped.set()
                    self._safe_stop(self._stop_locked)
                self.tick()  # one STOP per stall; if it failed, another after `watchdog_s` while the controller hangs
            elif self._keepalive_wall is not None and self._clock() - self._last_sent >= self._keepalive_wall:
                self._keep_alive()

    def _keep_alive(self) -> None:
        # Only while idle, and never in the way of an action: a busy link means frames are going out anyway.
        if not self._send_lock.acquire(blocking=False):
            return
        try:
            if self._moving is not None or self._estop.is_set() or self._closed.is_set():
                return
            # A link shared with another executor (the learner's training and scoring envs on one robot): that one's
            # frames keep the robot awake too, and a NOOP now could land in the middle of its action.
            shared = getattr(self.transmitter, "last_frame_at", None)
            if getattr(self.transmitter, "link_moving", False) or (
                    shared is not None and time.monotonic() - shared < self._keepalive_wall):
                return
            self.transmitter.send(ir.NOOP)
            self.keepalives_sent += 1
        except Exception as e:  # noqa: BLE001 - a background keep-alive must not kill the thread; the next action reports
            self.keepalive_errors += 1
            log.warning("keep-alive through %r failed: %s", self.transmitter, e)
        finally:
            self._last_sent = self._clock()  # also after a failure: retry at the next period, not in a tight loop
            self._send_lock.release()

    def wake(self) -> None:
        """Send wake_up, then wait one pause (robot time): what a run on the robot does first, since the robot may have
        gone to sleep while it stood waiting for the link (the keep-alive only covers idle time once the link is open), and a
        sleeping RoboSapien ignores movement without a word: the first actions, or a calibration's samples, would be
        lost. A robot that is awake takes the code as a no-op (the emulator does; an assumption for the toy)."""
        self.send_raw(ir.WAKE_UP)
        self._sleep(self.pause_s / self.speedup)

    def send_raw(self, command: str | int) -> None:
        """Send one command that is not an action (wake_up, sleep, noop, a raw code) while the robot is idle."""
        with self._send_lock:
            if self._moving is not None:
                raise RuntimeError(f"the robot is executing {self._moving}: raw commands wait for STOP")
            self.transmitter.send(command)
            self._last_sent = self._clock()

    def stop(self) -> None:
        """The controller's STOP, now (thread-safe); the transmitter retries STOP, being idempotent.

        Tried, it ends the watchdog's guard over the action even if it fails: the failure raises here, to the
        controller, once the transmitter's retries are spent; the watchdog has nothing to add on the same link."""
        with self._sending(), self._send_lock:
            self._guarded = False
            self._stop_locked()

    def _stop_locked(self) -> None:
        # Under the send lock. A STOP that went out ends the guard; one that failed leaves it as it was.
        self.transmitter.send(ir.STOP)
        self._moving = None
        self._guarded = False
        self._last_sent = self._clock()

    def _safe_stop(self, stop: Callable[[], None] | None = None) -> bool:
        try:
            (self.stop if stop is None else stop)()
            return True
        except HardwareError as e:  # the link is gone: one line the operator can act on, not a traceback
            log.error("could not send STOP through %s: %s; the robot may still be moving: stop it with its remote",
                      getattr(self.transmitter, "url", repr(self.transmitter)), e)
            return False
        except Exception:  # noqa: BLE001 - a failing STOP must not hide the error that got us here
            log.exception("could not send STOP through %r", self.transmitter)
            return False

    def emergency_stop(self) -> None:
        """Send STOP at once and refuse further actions until `clear_emergency()` (the hold in progress aborts)."""
        # The flag and its STOP under one hold of the send lock: the action thread sees the flag at once, but can send
        # nothing (its own STOP, or after `clear_emergency()` the next action) before this STOP is out. Otherwise a
        # late STOP from this thread could cut the next action short while the executor believes it is moving.
        # Not the controller's STOP: a failed one leaves the watchdog on guard, in case the controller hangs too.
        with self._send_lock:
            self._estop.set()
            self._safe_stop(self._stop_locked)
        log.warning("emergency stop")

    @property
    def emergency(self) -> bool:
        return self._estop.is_set()

    def clear_emergency(self) -> None:
        self._estop.clear()

    # -- actions ----------------------------------------------------------------------------------------------------
    def _send(self, command: str) -> None:
        with self._sending(), self._send_lock:
            if command != ir.STOP:  # under the lock: an emergency STOP that went out first is never followed by a move
                self._check_stops()
            self.transmitter.send(command)
            self._moving = None if command == ir.STOP else command
            self._guarded = command != ir.STOP
            self._last_sent = self._clock()

    def _check_stops(self) -> None:
        if self._estop.is_set():
            raise EmergencyStop("emergency stop during an action")
        if self._tripped.is_set():
            # The robot stopped while we were away: the action is not what was asked for, so say so.
            self._tripped.clear()
            raise WatchdogStop(f"the watchdog sent STOP after {self.watchdog_s} s without a tick")

    def _wait_until(self, deadline: float) -> None:
        while True:
            self._check_stops()  # also after the last slice, before the caller's next frame
            if (now := self._clock()) >= deadline:
                return
            self.tick()
            self._sleep(min(self._slice, deadline - now))

    def execute(self, action: object) -> None:
        """Run one macro action: command, hold, STOP (on every exit path), pause."""
        command = action_name(action)
        self._tripped.clear()  # a trip while idle (nothing moving) cannot happen; one from an old action is spent
        if self._closed.is_set():
            raise RuntimeError("the executor is closed")
        if self._estop.is_set():
            raise EmergencyStop("emergency stop is active: clear it before the next action")
        self.tick()
        try:
            self._send(command)
            start = self._clock()
            end = start + self.hold_s / self.speedup
            if self.repeat_every_s is None:
                self._wait_until(end)
            else:
                step = self.repeat_every_s / self.speedup
                next_repeat = start + step
                while next_repeat < end:
                    self._wait_until(next_repeat)
                    self._send(command)
                    next_repeat += step
                self._wait_until(end)
        except BaseException:
            self._safe_stop()
            raise
        self.stop()
        self.actions_done += 1
        self._wait_until(self._clock() + self.pause_s / self.speedup)

    # -- lifetime ---------------------------------------------------------------------------------------------------
    def _at_exit(self) -> None:
        if self._closed.is_set():
            return
        try:
            self.stop()
        except Exception as e:  # noqa: BLE001 - at exit there is no one left to raise to
            log.warning("exit: could not send STOP through %r: %s", self.transmitter, e)

    def close(self) -> None:
        """Send a last STOP and end the watchdog; the transmitter stays open (its owner closes it)."""
        if self._closed.is_set():
            return
        self._safe_stop()
        self._closed.set()
        if self._watchdog is not None:
            self._watchdog.join(timeout=1.0)
        _live.discard(self)

    def __enter__(self) -> ActionExecutor:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
