"""Hardware-in-the-loop emulator: the IR bridge on a pseudo-terminal, with the robot simulated in MuJoCo.

    python -m tasks.hardware.cli emulator [--speedup K] [--seed S] [--perception pose|ego] [--fov DEG]

prints the pty's path on its first stdout line; `make_robot_env("serial://<path>")` then runs the whole chain: policy
-> environment -> transmitter -> wire -> emulated robot -> perception -> policy.

It speaks the bridge's line protocol (README) and reads each line as the sketch does, byte for byte: every '\\r'
dropped, an empty line unanswered, one over 32 characters `ERR too-long`, requests case-sensitive with exactly one
space (`send 86`, `SEND  86` and `SEND 86 ` are refused as the board refuses them), replies ending in "\\r\\n"
(tests/test_hw_links.py feeds the compiled sketch and the emulator the same bytes). It adds requests of its own:
    PERCEIVE            -> MEAS {json Measurement, plus "rejected_holds" and "last_hold_s"}
    RESET <task> <k>    -> OK RESET        (episode k of scoring_test | training; position k % 10 in the scoring test)
    PING                -> PONG robosapien-emulator 2 speedup=<K>   (2: the bridge protocol's version)

Timing as the real robot: a SEND is acknowledged after the frame's 22-33 ms of IR. A movement command starts an action;
the STOP that ends it closes the action, and if the command was held 3.2 s (robot time = wall time x speedup, within
`hold_tolerance`), the emulator runs one simulated macro action (3.2 s gait + 0.4 s pause). A hold far from 3.2 s
(an emergency stop, or mismatched speed-ups) moves nothing and is counted in "rejected_holds" (since the last
RESET), which the emulator's perception turns into an error. Repeats of the held command are accepted; another
movement command during a hold, and the single-step commands, are refused with `ERR <hh> not-emulated ...` (the
simulation has no such primitive).

Power: `noop` and `wake_up` are acknowledged and move nothing; `sleep`, or `sleep_after_s` of robot time without any
frame, puts the robot to sleep, and a movement command then gets `ERR <hh> asleep ...` until `wake_up` (the real robot
would ignore it silently; the error makes a missing keep-alive visible).

Wires: `PtyServer` (a pseudo-terminal, Unix: `serial:///dev/pts/N`) and `TcpServer` (a loopback port, as an ESP32
Wi-Fi bridge: `socket://127.0.0.1:PORT`).

Cameras (`serve_cameras`, with a backend built with `cameras=SimCameras(...)`): after every RESET and macro action
the views are rendered and published to an MJPEG server; then the STOP that ends an action is acknowledged only once
the action is simulated and its frames published, as a real robot has finished moving when its STOP is answered.
When the simulated episode has ended before the host noticed (the host's cameras judge goals and outs), the physics
goes on with each further action until RESET, as the real world would.

The simulation-facing code is `DmControlBackend` alone: swap it to follow the simulation's API.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import re
import select
import socket
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

from tasks.hardware import ir
from tasks.hardware.errors import platform_error
from tasks.hardware.executor import ACTIONS, HOLD_S
from tasks.hardware.perception import Measurement
from tasks.hardware.transmitters import EMULATOR_NAME, ERR, MAX_LINE, NO_CODE, PROTOCOL_VERSION, send_echo

log = logging.getLogger(__name__)

IDENTITY = f"{EMULATOR_NAME} {PROTOCOL_VERSION}"
PERCEPTIONS = ("pose", "ego")  # what PERCEIVE serves: the robot's pose and the ball, or what a head camera would see
HOLD_TOLERANCE = 0.5  # the relative error of a hold that still runs a macro action; a fraction in (0, 1)
SIM_OUTCOMES = {None: "none", "success": "success", "failure": "failure", "fall": "fall", "timeout": "none"}
# The sketch's own refusals, word for word: the emulator stands in for the board, so a host must see what a board says.
TOO_LONG = f"{ERR} too-long"
UNKNOWN_REQUEST = f"{ERR} unknown-request"
SEND_SYNTAX = "syntax SEND needs two hex digits, got"
BAD_CODE = "bad-code outside 80..FF"


class SimBackend(Protocol):
    """What the emulator needs of a simulation."""

    def reset(self, task: str, episode: int) -> None: ...

    def step(self, action: int) -> None: ...

    def measurement(self) -> Measurement: ...


class DmControlBackend:
    """The project's dm-control tasks (`tasks.load`), one environment per task, seeded once.

    `perception="pose"` serves ground-truth robot pose and ball position; `"ego"` serves what a head camera would see:
    egocentric ball and posts (from `tasks.state.compute_state`), the ball left out beyond `fov_deg`.
    """

    def __init__(self, seed: int = 0, *, perception: str = PERCEPTIONS[0], fov_deg: float | None = None,
                 cameras: Any = None, **task_kwargs: Any) -> None:
        if perception not in PERCEPTIONS:
            raise ValueError(f"perception: expected one of {', '.join(map(repr, PERCEPTIONS))}, got {perception!r}")
        if fov_deg is not None and not 0 < fov_deg <= 360:
            raise ValueError(f"fov_deg: expected a number in (0, 360], got {fov_deg!r}")
        self.seed, self.perception, self.fov_deg, self._task_kwargs = seed, perception, fov_deg, task_kwargs
        self.cameras = cameras  # a tasks.hardware.sim_cameras.SimCameras: rendered views for the MJPEG server
        self._envs: dict[str, Any] = {}
        self._env: Any = None
        self._last: Any = None

    @property
    def physics(self) -> Any:
        """The current episode's `tasks.physics.SoccerPhysics` (None before the first RESET): the simulation's own record."""
        return None if self._env is None else self._env.physics

    def model_physics(self, task: str = "scoring_test") -> Any:
        """The physics of `task`'s environment (made if need be, not reset): for what depends on the model alone, such
        as the head camera's lens."""
        return self._load(task).physics

    def _load(self, task: str) -> Any:
        if task not in self._envs:
            import tasks

            self._envs[task] = tasks.load(task, seed=self.seed, **self._task_kwargs)
        return self._envs[task]

    def reset(self, task: str, episode: int) -> None:
        env = self._load(task)
        if task == "scoring_test":
            env.task.select_position(episode % 10)
        self._env, self._last = env, env.reset()

    def step(self, action: int) -> None:
        if self._env is None:
            raise RuntimeError("no episode: RESET first")
        if self._last.last():
            # The simulated episode ended (a goal, an out, a fall) before the host saw it: a real world goes on, so the
            # physics does too (the task's own macro action, outside the episode's bookkeeping) until RESET.
            task, physics = self._env.task, self._env.physics
            task.before_step(action, physics)
            physics.step()
            task.after_step(physics)
            return
        self._last = self._env.step(action)

    def close(self) -> None:
        """Release the cameras' rendering contexts (the serving thread calls it as it ends)."""
        if self.cameras is not None:
            self.cameras.close()

    def frames(self) -> dict[str, Any]:
        """The camera views of the current state (BGR images), or {} without cameras or an episode."""
        if self.cameras is None or self._env is None:
            return {}
        return self.cameras.frames(self._env.physics)

    def measurement(self) -> Measurement:
        if self._env is None:
            raise RuntimeError("no episode: RESET first")
        physics, task = self._env.physics, self._env.task
        outcome = SIM_OUTCOMES[task.outcome]
        common = {"fallen": task.outcome == "fall", "outcome": outcome, "time_s": float(physics.data.time)}
        if self.perception == "pose":
            pose, ball = physics.robot_pose(), physics.ball_position()
            return Measurement(robot_pose=tuple(pose.tolist()), ball_xy=tuple(ball[:2].tolist()), **common)
        from tasks.state import INDEX, compute_state

        s = compute_state(**physics.measurements())
        ball = (s[INDEX["ball_x_ego"]], s[INDEX["ball_y_ego"]])
        if self.fov_deg is not None and abs(s[INDEX["ball_angle"]]) > 0.5 * self.fov_deg * 3.141592653589793 / 180:
            ball = None
        return Measurement(ball_ego=ball, left_post_ego=(s[INDEX["left_post_x_ego"]], s[INDEX["left_post_y_ego"]]),
                           right_post_ego=(s[INDEX["right_post_x_ego"]], s[INDEX["right_post_y_ego"]]), **common)


class Emulator:
    """The bridge protocol and the emulated robot's timing, independent of any wire (see `PtyServer`)."""

    def __init__(self, backend: SimBackend, *, speedup: float = 1.0, hold_s: float = HOLD_S,
                 hold_tolerance: float = HOLD_TOLERANCE, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup: expected a positive number, got {speedup!r}")
        if not 0 < hold_tolerance < 1:
            raise ValueError(f"hold_tolerance: expected a fraction in (0, 1), got {hold_tolerance!r}")
        self.backend, self.speedup, self.hold_s, self.hold_tolerance = backend, speedup, hold_s, hold_tolerance
        self._clock, self._sleep = clock, sleep
        # Held while a request and the simulation work it starts run, so camera frames never show a half-done step.
        self.lock = threading.RLock()
        self.frame_store: Any = None  # a tasks.hardware.mjpeg.FrameStore to publish camera views to (serve_cameras)
        self._moving: tuple[str, float] | None = None
        self.sleep_after_s: float | None = None
        self.asleep = False
        self._last_frame = clock()
        self.rejected_holds = 0
        self.last_hold_s: float | None = None
        self.executed: list[int] = []
        self.received: list[str] = []

    def handle(self, line: str) -> tuple[str | None, Callable[[], None] | None]:
        """Answer one line (what came before its '\\n', a character a byte) as the sketch's reader and handler do;
        returns (reply, work to do after the reply is on the wire)."""
        kept = line.replace("\r", "")  # the reader drops every '\r', not only the one before '\n'
        if len(kept) > MAX_LINE:
            return TOO_LONG, None
        if not kept:
            return None, None
        request = reader_request(line)
        self.received.append(request)
        # Exact, case-sensitive matches, as the sketch's strcmp and strncmp: a host that sends "ping" or "SEND  86"
        # is refused here as it would be by the board.
        if request == "PING":
            return f"PONG {IDENTITY} speedup={self.speedup:g}", None
        if request.startswith("SEND "):
            return self._send(request[5:])
        if request == "PERCEIVE":
            data = dataclasses.asdict(self.backend.measurement())
            data.update(rejected_holds=self.rejected_holds, last_hold_s=self.last_hold_s)
            return "MEAS " + json.dumps(data, separators=(",", ":")), None
        if request == "RESET" or request.startswith("RESET "):
            words = request.split(" ")
            if len(words) != 3 or not words[1] or not re.fullmatch(r"[0-9]+", words[2]):
                return "ERR syntax: RESET <task> <episode>", None
            # The count is the episode's: a hold rejected before (a manual `send`, an earlier run on this emulator)
            # must not fail the next run's first measurement.
            self._moving, self.rejected_holds, self.last_hold_s = None, 0, None
            self.backend.reset(words[1], int(words[2]))
            self.publish_frames()
            return "OK RESET", None
        return f"{UNKNOWN_REQUEST} {request}", None  # the whole line, as the sketch echoes it

    def _send(self, arg: str) -> tuple[str, Callable[[], None] | None]:
        """`SEND <arg>`: `arg` is all that follows the one space, so a second argument or a trailing space is part
        of it and makes it no code, as in the sketch."""
        if send_echo(arg) == NO_CODE:  # the sketch's rule: exactly two hex digits
            return refuse_send(arg, f"{SEND_SYNTAX} {arg}"), None
        code = int(arg, 16)
        if not ir.MIN_CODE <= code <= ir.MAX_CODE:
            return refuse_send(arg, BAD_CODE), None
        name = ir.CODE_NAMES.get(code)
        now = self._clock()
        idle = (now - self._last_frame) * self.speedup
        if self.sleep_after_s is not None and self._moving is None and idle > self.sleep_after_s:
            self.asleep = True
        self._last_frame = now
        if name in (ir.NOOP, ir.WAKE_UP, ir.SLEEP):
            self.asleep = name == ir.SLEEP or (self.asleep and name == ir.NOOP)
            self._transmit(code)
            return f"OK {code:02X}", None
        if name is None or (name != ir.STOP and name not in ACTIONS):
            return refuse_send(arg, f"not-emulated ({name or 'no table entry'})"), None
        if self.asleep and name != ir.STOP:
            return refuse_send(arg, f"asleep: {name} ignored, the robot is asleep (no frame for {idle:.0f} s of robot "
                                     "time, or sleep); send wake_up"), None
        if name != ir.STOP:
            if self._moving is not None and self._moving[0] != name:
                return refuse_send(arg, f"not-emulated: {name} while {self._moving[0]} is held (STOP first)"), None
            if self._moving is None:
                self._moving = (name, now)
            self._transmit(code)
            return f"OK {code:02X}", None
        moving, self._moving = self._moving, None
        self._transmit(code)
        if moving is None:
            return f"OK {code:02X}", None
        held = (now - moving[1]) * self.speedup
        self.last_hold_s = held
        if abs(held - self.hold_s) > self.hold_tolerance * self.hold_s:
            self.rejected_holds += 1
            log.warning("emulator: %s held %.3f s (robot time), not %.1f s: ignored", moving[0], held, self.hold_s)
            return f"OK {code:02X}", None
        action = ACTIONS.index(moving[0])

        def run() -> None:
            self.backend.step(action)
            self.executed.append(action)
            self.publish_frames()

        return f"OK {code:02X}", run

    def serve_cameras(self, host: str = "127.0.0.1", port: int = 0, *, period_s: float = 0.1) -> Any:
        """Start an MJPEG server of the backend's camera views (`/overhead.mjpg`, `/head.mjpg`); returns it."""
        from tasks.hardware.mjpeg import FrameStore, MjpegServer

        if getattr(self.backend, "cameras", None) is None:
            raise ValueError("serve_cameras: the simulation backend has no cameras (DmControlBackend(cameras=...))")
        with self.lock:
            self.frame_store = FrameStore(self.lock)
            self.publish_frames()
        return MjpegServer(self.frame_store, host, port, period_s=period_s).start()

    def publish_frames(self) -> None:
        if self.frame_store is not None:
            frames = self.backend.frames()
            if frames:
                self.frame_store.publish(frames)

    def _transmit(self, code: int) -> None:
        # The bridge acknowledges once the frame is out: 22-33 ms of IR at the robot's speed.
        self._sleep(ir.frame_duration_us(ir.encode(code)) * 1e-6 / self.speedup)


def refuse_send(arg: str, reason: str) -> str:
    """The refusal of `SEND <arg>`: `ERR <hh> <reason>`, echoing the code (or NO_CODE when it is not one), so the
    host can tell it from a late refusal of an earlier SEND."""
    return f"{ERR} {send_echo(arg)} {reason}"


def reader_request(line: str) -> str:
    """What the sketch's handler is given for `line`: its reader drops every '\\r', and a NUL ends the C string."""
    return line.replace("\r", "").split("\0", 1)[0]


class _LineServer:
    """Answers the emulator's line protocol on one byte stream; subclasses provide the wire."""

    def __init__(self, emulator: Emulator) -> None:
        self.emulator = emulator
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.errors: list[str] = []

    def _serve_stream(self, read: Callable[[], bytes | None], write: Callable[[bytes], None]) -> None:
        """Serve lines from `read` (b"" = closed, None = nothing yet) until stop or end of stream."""
        buf = b""
        while not self._stop.is_set():
            try:
                data = read()
            except (OSError, ValueError):
                return
            if data is None:
                continue
            if not data:
                return
            buf += data
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                # One character a byte, nothing stripped: the sketch keeps a line's bytes as they came, spaces, tabs and
                # all, and echoes them in its refusals.
                self._answer(raw.decode("latin-1"), write)

    def _answer(self, line: str, write: Callable[[bytes], None]) -> None:
        with self.emulator.lock:
            self._answer_locked(line, write)

    def _answer_locked(self, line: str, write: Callable[[bytes], None]) -> None:
        try:
            reply, work = self.emulator.handle(line)
        except Exception as e:  # noqa: BLE001 - a failing simulation must answer, not kill the bridge
            log.exception("emulator: %r failed", line)
            self.errors.append(f"{line}: {e}")
            reason = f"sim-error {type(e).__name__}: {e}".replace("\n", " ")
            request = reader_request(line)
            # A SEND's refusal echoes its code, whatever refused it; other requests' refusals are bare.
            sent = request.startswith("SEND ")
            reply, work = (refuse_send(request[5:], reason) if sent else f"{ERR} {reason}"), None
        # A real robot has finished its action when its STOP is acknowledged; the simulation runs it on STOP. With
        # cameras, the acknowledgement waits for it, so no frame the host reads afterwards shows the world before it.
        if self.emulator.frame_store is not None:
            self._work(work)
            self._reply(reply, write)
        else:
            if self._reply(reply, write):
                self._work(work)

    def _reply(self, reply: str | None, write: Callable[[bytes], None]) -> bool:
        if reply is None:
            return True
        try:
            # Arduino's println ends a line with "\r\n": a host must cope with the '\r' on the board, so here too.
            write(reply.encode("latin-1", "replace") + b"\r\n")
            return True
        except OSError:
            return False

    def _work(self, work: Callable[[], None] | None) -> None:
        if work is None:
            return
        try:
            work()
        except Exception as e:  # noqa: BLE001 - reported on the next PERCEIVE as well as logged
            log.exception("emulator: macro action failed")
            self.errors.append(f"step: {e}")

    def serve_forever(self) -> None:
        try:
            self._serve()
        finally:
            close = getattr(self.emulator.backend, "close", None)
            if close is not None:
                close()  # in this thread: the one that rendered

    def _serve(self) -> None:
        raise NotImplementedError

    def start(self) -> _LineServer:
        self._thread = threading.Thread(target=self.serve_forever, name="robosapien-emulator", daemon=True)
        self._thread.start()
        return self

    def _join(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def __enter__(self) -> _LineServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> None:
        raise NotImplementedError


class PtyServer(_LineServer):
    """Serves an Emulator on a pseudo-terminal: `path` is the slave to open as a serial port (Unix only)."""

    def __init__(self, emulator: Emulator) -> None:
        try:
            import tty
        except ImportError:  # pragma: no cover - Windows
            raise platform_error("the emulator on a pseudo-terminal", "pty and tty (Unix); use TcpServer") from None
        super().__init__(emulator)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: a clean 8-bit line like a USB serial port
        self.path = os.ttyname(self._slave)
        self.url = f"serial://{self.path}"

    def _read(self) -> bytes | None:
        ready, _, _ = select.select([self._master], [], [], 0.05)
        return os.read(self._master, 4096) if ready else None

    def _serve(self) -> None:
        """Answer requests until `stop()` (or the master fails)."""
        self._serve_stream(self._read, lambda b: os.write(self._master, b) and None)

    def stop(self) -> None:
        """Stop serving and close the pty (a connected client sees its device vanish)."""
        self._join()
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self._master = self._slave = -1


class TcpServer(_LineServer):
    """Serves an Emulator on a TCP port, one client at a time, as the ESP32 Wi-Fi bridge does (`socket://HOST:PORT`).

    `port=0` picks a free one; `address` is (host, port) once bound."""

    def __init__(self, emulator: Emulator, host: str = "127.0.0.1", port: int = 0) -> None:
        super().__init__(emulator)
        self._sock = socket.create_server((host, port))
        self._sock.settimeout(0.05)
        self.address = self._sock.getsockname()[:2]
        self.url = f"socket://{self.address[0]}:{self.address[1]}"
        self._client: socket.socket | None = None

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conn.settimeout(0.05)
            self._client = conn

            def read(c: socket.socket = conn) -> bytes | None:
                try:
                    return c.recv(4096)
                except TimeoutError:
                    return None

            with conn:
                self._serve_stream(read, conn.sendall)
            self._client = None

    def stop(self) -> None:
        self._join()
        for s in (self._client, self._sock):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
