"""Transmitters: one small interface (`send(command)`, `close()`, context manager), backends chosen by URL.

    serial:///dev/ttyUSB0[?baud=115200&timeout=2&retries=3&boot_wait=3]  the IR bridge's line protocol (README)
    serial://COM3                                                        the same on Windows
    socket://HOST:PORT[?timeout=2&retries=3]                             the same over TCP (an ESP32 Wi-Fi bridge)
    lirc-dev:///dev/lirc0[?duty_cycle=33]                                the kernel's LIRC device (gpio-ir-tx), no daemon
    lirc:///var/run/lirc/lircd[?remote=ROBOSAPIEN&timeout=5&retries=3]   lircd's Unix socket (or lirc://HOST:PORT)
    dry:                                                                 log and record what would be sent

A command is a name from `tasks.hardware.ir.COMMANDS` or a raw code 0x80..0xFF (lircd sends named keys only).

Retry policy: a command is resent only where that is safe. STOP is idempotent, so it is retried after a time-out or
a lost link. Any command whose request line did not reach the device (the write failed) is resent after a reconnect.
A movement command that may already have reached the robot is never resent: the error goes up, and the executor's
STOP-on-every-exit makes the robot safe. Reconnecting is bounded (`retries` tries, `retry_delay` apart).
"""

from __future__ import annotations

import errno
import logging
import os
import re
import socket
import struct
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from types import TracebackType
from typing import Any
from urllib.parse import parse_qsl, urlsplit

from tasks.hardware import ir
from tasks.hardware.errors import (
    CommandRefusedError,
    ConfigError,
    DeviceLostError,
    TransmitterError,
    TransmitTimeoutError,
    UnknownCommandError,
    missing_package,
    platform_error,
)

try:  # Unix only; pyserial raises it from a port whose tty vanished. Windows ports raise SerialException instead.
    import termios

    _TTY_ERRORS: tuple[type[BaseException], ...] = (termios.error,)
except ImportError:  # pragma: no cover - Windows
    _TTY_ERRORS = ()

log = logging.getLogger(__name__)

# The IR bridge's line protocol (README, "The serial bridge's line protocol"), declared here once: the emulator speaks
# it from these, and a test reads the sketch (firmware/robosapien_ir_bridge/) to check that it agrees with them.
PROTOCOL_VERSION = 2  # what PONG's identity carries after the name: "robosapien-ir-bridge 2"
BRIDGE_NAME = "robosapien-ir-bridge"
EMULATOR_NAME = "robosapien-emulator"
ERR = "ERR"
# The bridge's failsafe (the sketch's FAILSAFE_MS): it stops a walk or turn itself once the host has sent nothing for
# this long, so a hold the host times must be shorter, or re-sent within it (`repeat_every_s`).
BRIDGE_FAILSAFE_S = 5.0
NO_CODE = "?"  # what a SEND refusal echoes when SEND's argument is not two hex digits (it names no code)
MAX_LINE = 32  # the longest request line the bridge reads ('\r' not counted); a longer one gets ERR too-long
SKETCH = "tasks/hardware/firmware/robosapien_ir_bridge/robosapien_ir_bridge.ino"
_CODE = re.compile(r"[0-9A-Fa-f]{2}")


def send_echo(argument: str) -> str:
    """What a refusal of `SEND <argument>` echoes after ERR: the code as two upper-case hex digits, or NO_CODE."""
    return argument.upper() if _CODE.fullmatch(argument) else NO_CODE


def is_send_refusal(line: str) -> bool:
    """Whether a reply line is a SEND's refusal in protocol 2 (`ERR <hh> <reason>` or `ERR ? <reason>`)."""
    words = line.split(" ")
    return len(words) >= 2 and words[0] == ERR and (words[1] == NO_CODE or bool(_CODE.fullmatch(words[1])))


def protocol_version(identity: str) -> int | None:
    """The protocol version a PONG identity carries (`robosapien-ir-bridge 2`), or None where it names none."""
    words = identity.split()
    if len(words) >= 2 and words[0] in (BRIDGE_NAME, EMULATOR_NAME) and re.fullmatch(r"[0-9]+", words[1]):
        return int(words[1])
    return None


# Codes safe to send again after a time-out or a lost link: repeating them changes nothing.
IDEMPOTENT = frozenset({ir.COMMANDS[ir.STOP], ir.COMMANDS[ir.NOOP], ir.COMMANDS[ir.WAKE_UP]})
BRIDGE_BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 230400, 250000, 500000, 1000000)


class Transmitter(ABC):
    """Sends RoboSapien commands: a name from `tasks.hardware.ir.COMMANDS` or a raw code 0x80..0xFF."""

    url: str = ""
    # Re-send the held command every this many seconds of the hold (the URL's `repeat=`), for a lossy IR path; None:
    # once. The executor takes it where it is given no repeat_every_s of its own.
    repeat_every_s: float | None = None

    def send(self, command: str | int) -> None:
        """Send one command frame; raises UnknownCommandError for names outside the table and codes outside
        0x80..0xFF, TransmitterError subclasses for delivery failures."""
        self._send(ir.command_code(command))  # refuses unknown commands before anything reaches a device

    @abstractmethod
    def _send(self, code: int) -> None: ...

    @abstractmethod
    def close(self) -> None:
        """Release the device; closing twice is harmless."""

    def __enter__(self) -> Transmitter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.url!r})"


class _Reconnecting(Transmitter):
    """A transmitter over a link that can drop (a socket, a serial port): `retries` bounded reconnects."""

    retries: int
    retry_delay: float

    @abstractmethod
    def _open(self) -> None:
        """Open the link; raises TransmitterError."""

    @abstractmethod
    def _drop(self) -> None:
        """Forget a broken link."""

    def _reconnect(self, cause: BaseException) -> None:
        self._drop()
        last: BaseException = cause
        for attempt in range(1, self.retries + 1):
            time.sleep(self.retry_delay)
            try:
                self._open()
                log.warning("%s: reconnected after %d tries", self.url, attempt)
                return
            except TransmitterError as e:
                last = e
        why = str(last).removeprefix(f"{self.url}: ")  # the open's error names this link too: say it once
        raise DeviceLostError(f"{self.url}: link lost and {self.retries} reconnects failed: {why}") from cause


class DryTransmitter(Transmitter):
    """Sends nothing: logs each command and appends it to `sent` (tests, rehearsals)."""

    def __init__(self, url: str = "dry:", *, clock: Callable[[], float] = time.monotonic) -> None:
        self.url = url
        self.sent: list[str] = []
        self.times: list[float] = []
        self._clock = clock
        self._lock = threading.Lock()
        self.closed = False

    def _send(self, code: int) -> None:
        if self.closed:
            raise DeviceLostError(f"{self.url}: transmitter is closed")
        with self._lock:
            self.sent.append(ir.CODE_NAMES.get(code, f"{code:#04x}"))  # names where the table has one
            self.times.append(self._clock())
        log.info("dry: would send %s", ir.describe(code))

    def close(self) -> None:
        self.closed = True


class LircTransmitter(_Reconnecting):
    """lircd via the `lirc` package: `send_once(remote, key)` with the key named as the command."""

    def __init__(self, address: str | tuple[str, int], *, remote: str = "ROBOSAPIEN", timeout: float = 5.0,
                 retries: int = 3, retry_delay: float = 0.5, url: str = "") -> None:
        self.url = url or f"lirc://{address}"
        self.address, self.remote, self.timeout = address, remote, timeout
        self.retries, self.retry_delay = retries, retry_delay
        self._lock = threading.Lock()
        self._client: Any = None
        self._open()

    def _open(self) -> None:
        try:
            import lirc  # lazily: only this backend needs the package
            from lirc.exceptions import LircError
        except ImportError as e:
            raise missing_package(self.url, e) from None

        family = socket.AF_INET if isinstance(self.address, tuple) else socket.AF_UNIX
        sock = socket.socket(family, socket.SOCK_STREAM)
        try:
            conn = _lircd_connection_class()(address=self.address, socket=sock, timeout=self.timeout)
            self._client = lirc.Client(connection=conn)
        except (LircError, OSError) as e:
            sock.close()
            self._client = None
            # lirc wraps the socket's error in a message that prints the socket object: name the error itself.
            cause = e if isinstance(e, OSError) else e.__context__ if isinstance(e.__context__, OSError) else e
            why = cause.strerror if isinstance(cause, OSError) and cause.strerror else str(cause)
            where, check = ((f"{self.address[0]}:{self.address[1]}", "are the host and port")
                            if isinstance(self.address, tuple) else (repr(self.address), "is the socket path"))
            raise DeviceLostError(f"{self.url}: cannot connect to lircd at {where}: {why} "
                                  f"(is lircd running, and {check} right?)") from e

    def _drop(self) -> None:
        if self._client is not None:
            try:
                self._client.close()
            except OSError:
                pass
        self._client = None

    def _send(self, code: int) -> None:
        from lirc.exceptions import LircdCommandFailureError, LircError

        command = ir.CODE_NAMES.get(code)
        if command is None:
            raise UnknownCommandError(f"{self.url}: lircd sends named keys only, and {code:#04x} has none in "
                                      "lircd/robosapien.lircd.conf (use lirc-dev:// or serial:// for raw codes)")
        with self._lock:
            for attempt in range(self.retries + 1):
                if self._client is None:
                    self._reconnect(DeviceLostError("not connected"))
                try:
                    self._client.send_once(self.remote, command)
                    return
                except LircdCommandFailureError as e:
                    raise CommandRefusedError(
                        f"{self.url}: lircd refused SEND_ONCE {self.remote} {command}: {e} (is "
                        "lircd/robosapien.lircd.conf installed and the remote name right?)") from e
                except TimeoutError as e:
                    self._drop()  # a late reply would otherwise be read as the next command's
                    if code not in IDEMPOTENT or attempt == self.retries:
                        raise TransmitTimeoutError(f"{self.url}: no reply from lircd to SEND_ONCE {self.remote} "
                                                   f"{command} within {self.timeout} s") from e
                except (LircError, OSError) as e:
                    self._drop()
                    # lircd answers only after transmitting, so a lost socket may have sent the frame already.
                    if code not in IDEMPOTENT or attempt == self.retries:
                        raise DeviceLostError(f"{self.url}: connection to lircd lost while sending {command}: {e}") \
                            from e
                log.warning("%s: retrying %s (attempt %d)", self.url, command, attempt + 2)

    def close(self) -> None:
        with self._lock:
            self._drop()


_LIRCD_CONNECTION: type | None = None


def _lircd_connection_class() -> type:
    """`lirc.LircdConnection` with a line reader that sees end of file and lines split across packets.

    lirc 3.1's reader returns "" forever once lircd closes the socket (the client then spins without end) and splits
    each packet on its own; this one raises LircdSocketError on EOF and keeps a partial line for the next packet.
    """
    global _LIRCD_CONNECTION
    if _LIRCD_CONNECTION is None:
        import lirc
        from lirc.exceptions import LircdSocketError

        class _Connection(lirc.LircdConnection):
            _rx = b""

            def readline(self) -> str:
                while b"\n" not in self._rx:
                    try:
                        packet = self._socket.recv(4096)
                    except TimeoutError:
                        raise TimeoutError(f"no reply from lircd within {self._socket.gettimeout()} s") from None
                    except OSError as e:
                        raise LircdSocketError(f"reading from lircd failed: {e}") from e
                    if not packet:
                        raise LircdSocketError("lircd closed the connection")
                    self._rx += packet
                line, self._rx = self._rx.split(b"\n", 1)
                return line.decode("utf-8", "replace")

        _LIRCD_CONNECTION = _Connection
    return _LIRCD_CONNECTION


class SerialTransmitter(_Reconnecting):
    """The IR bridge on a serial port (a microcontroller, or the emulator on a pseudo-terminal), or on any link
    pyserial's `serial_for_url` opens: `COM3`, `/dev/ttyUSB0`, `socket://HOST:PORT` (a Wi-Fi bridge), `rfc2217://`.

    Line protocol (ASCII, one request, one reply, "\\n" ends a line; lines starting with "#" are the bridge's log and
    are skipped):  `PING` -> `PONG <identity>`;  `SEND <hh>` -> `OK <hh>` once the frame is out, or `ERR <hh> <reason>`.
    Both SEND replies echo the code, so a late reply to an interrupted earlier request is told from this one's.

    `protocol` is the version PONG named. A bridge on protocol 1 answers a refused SEND with a bare `ERR <reason>`: it
    is still driven, any ERR taken as the answer as that protocol has it, and one warning says to re-flash the sketch
    (SKETCH). A PONG naming no version is taken for protocol 1; one naming a newer protocol than this host's is refused.
    """

    failsafe_s = BRIDGE_FAILSAFE_S  # the longest the bridge lets a walk go on without hearing from the host

    def __init__(self, port: str, *, baud: int = 115200, timeout: float = 2.0, retries: int = 3,
                 retry_delay: float = 0.2, boot_wait: float = 3.0, url: str = "") -> None:
        self.url = url or f"serial://{port}"
        self.port, self.baud, self.timeout = port, baud, timeout
        self.retries, self.retry_delay, self.boot_wait = retries, retry_delay, boot_wait
        self.identity = ""
        self.protocol = 0  # the version PONG names (protocol_version); 1 for a bridge whose PONG names none
        self._warned_protocol = False
        self._lock = threading.RLock()
        self._ser: Any = None
        self._buf = b""
        self._open()

    # -- link ------------------------------------------------------------------------------------------------------
    def _open(self) -> None:
        try:
            import serial  # lazily: pyserial is needed by this backend only
        except ImportError as e:
            raise missing_package(self.url, e) from None

        try:
            self._ser = serial.serial_for_url(self.port, self.baud, timeout=0.05, write_timeout=self.timeout)
        except (serial.SerialException, OSError, ValueError) as e:
            self._ser = None
            what = "reach the bridge at" if "://" in self.port else "open serial port"
            raise DeviceLostError(f"{self.url}: cannot {what} {self.port!r}: {e}") from e
        self._buf = b""
        # Opening the port resets most Arduinos (DTR), and they take a second or two to boot: ping until one answers.
        # What else the port says meanwhile is not a stale reply but a sign of the wrong device (a web server, a
        # modem): it is kept for the error, not logged line by line.
        deadline = time.monotonic() + self.boot_wait
        heard: list[str] = []
        while True:
            try:
                # Any ERR answers PING: the bridge's protocol, and so its ERR form, is what PING finds out.
                reply = self._exchange("PING", min(self.timeout, 0.5), _pong_or_err, heard=heard)
            except (_WriteFailed, DeviceLostError) as e:
                self._drop()
                if heard:
                    raise DeviceLostError(_not_a_bridge(self.url, heard)) from e
                raise DeviceLostError(f"{self.url}: the port opened but failed at once: {e}") from e
            except TransmitTimeoutError:
                if time.monotonic() >= deadline:
                    self._drop()
                    if heard:
                        raise DeviceLostError(_not_a_bridge(self.url, heard)) from None
                    raise DeviceLostError(f"{self.url}: the bridge did not answer PING within {self.boot_wait} s "
                                          "(wrong port or baud rate, or no bridge firmware?)") from None
                continue
            if reply.split(" ", 1)[0] == "PONG":
                self.identity = reply[5:].strip()
                self.protocol = self._check_protocol(self.identity)
                return
            if time.monotonic() >= deadline:
                self._drop()
                raise TransmitterError(f"{self.url}: expected PONG to PING, got {reply!r}")
            time.sleep(0.1)  # an ERR while the bridge boots: ask again, gently

    def _check_protocol(self, identity: str) -> int:
        """The protocol to speak with a bridge that PONGed `identity`; refuses one newer than this host's."""
        version = protocol_version(identity)
        if version == PROTOCOL_VERSION:
            return version
        if version is not None and version > PROTOCOL_VERSION:
            self._drop()
            # A newer protocol may mean anything; guessing could mistake one command's reply for another's.
            raise ConfigError(f"{self.url}: the bridge speaks protocol {version} ({identity!r}) and this host "
                              f"protocol {PROTOCOL_VERSION}: update this project, or flash the sketch it ships "
                              f"({SKETCH})")
        if not self._warned_protocol:  # once per transmitter, not on every reconnect
            self._warned_protocol = True
            what = f"speaks protocol {version}" if version is not None else \
                f"names no protocol version ({identity!r}), taken for protocol 1"
            log.warning("%s: the bridge %s, whose SEND refusals name no code, so a late refusal of an interrupted "
                        "command can be taken for the next one's: re-flash %s for protocol %d", self.url, what,
                        SKETCH, PROTOCOL_VERSION)
        return 1

    def _drop(self) -> None:
        if self._ser is not None:
            try:
                self._ser.close()
            except Exception:  # noqa: BLE001 - closing a dead port may raise anything; it is gone either way
                pass
        self._ser = None

    def _write(self, line: str) -> None:
        import serial

        try:
            self._ser.reset_input_buffer()  # a stale reply must not answer this request
            self._buf = b""
            self._ser.write(line.encode("ascii") + b"\n")
            self._ser.flush()
        except serial.SerialTimeoutException as e:
            raise TransmitTimeoutError(f"{self.url}: writing {line!r} timed out after {self.timeout} s") from e
        except (serial.SerialException, OSError, *_TTY_ERRORS) as e:
            raise _WriteFailed(str(e)) from e

    def _readline(self, timeout: float, accept: Callable[[str], bool] | None = None, *,
                  heard: list[str] | None = None) -> str:
        """The next accepted line; others are logged as stale replies, or with `heard` collected there quietly."""
        import serial

        deadline = time.monotonic() + timeout
        ignored: list[str] = []
        while True:
            while b"\n" in self._buf:
                raw, self._buf = self._buf.split(b"\n", 1)
                line = raw.decode("ascii", "replace").strip()
                if line.startswith("#"):
                    log.debug("%s bridge: %s", self.url, line)
                elif line and (accept is None or accept(line)):
                    return line
                elif line and heard is not None:
                    heard.append(line)
                elif line:
                    # A late answer to an earlier, interrupted request (a signal, a time-out): not ours.
                    log.warning("%s: ignoring stale reply %r", self.url, line)
                    ignored.append(line)
            if time.monotonic() >= deadline:
                extra = f" (ignored: {', '.join(map(repr, ignored))})" if ignored else ""
                raise TransmitTimeoutError(f"no reply within {timeout} s{extra}")
            try:
                chunk = self._ser.read(max(1, self._ser.in_waiting))
            except (serial.SerialException, OSError, *_TTY_ERRORS) as e:
                raise DeviceLostError(f"{self.url}: device lost while reading: {e}") from e
            self._buf += chunk

    def _exchange(self, line: str, timeout: float, accept: Callable[[str], bool] | None = None, *,
                  heard: list[str] | None = None) -> str:
        self._write(line)
        return self._readline(timeout, accept, heard=heard)

    # -- public --------------------------------------------------------------------------------------------------
    def request(self, line: str, *, retry: bool = False, timeout: float | None = None,
                expect: str | None = None) -> str:
        """Send one request line and return the reply line, reconnecting on a lost link.

        `expect` is the start of the success reply (e.g. "OK 86"); a refusal answers too: for `SEND <hh>` the one that
        echoes hh (`ERR <hh> ...`), for other requests an ERR that is not a SEND's refusal (on a protocol-1 bridge,
        any ERR). Other lines are stale replies to an interrupted earlier request and are skipped. `retry=True` marks a
        request as safe to repeat (idempotent): it is resent after a time-out or a lost link; otherwise it is resent
        only when its line never reached the device.
        """
        accept = None if expect is None else self._answers(line, expect)
        timeout = self.timeout if timeout is None else timeout
        with self._lock:
            for attempt in range(self.retries + 1):
                last = attempt == self.retries
                try:
                    if self._ser is None:
                        self._reconnect(DeviceLostError("not connected"))
                    return self._exchange(line, timeout, accept)
                except _WriteFailed as e:
                    self._drop()
                    if last:
                        raise DeviceLostError(f"{self.url}: device lost while writing {line!r}: {e}") from e
                except DeviceLostError:
                    self._drop()
                    if not retry or last:
                        raise
                except TransmitTimeoutError as e:
                    if not retry or last:
                        raise TransmitTimeoutError(f"{self.url}: {line!r}: {e}") from e
                log.warning("%s: retrying %r (attempt %d)", self.url, line, attempt + 2)
            raise AssertionError("unreachable")

    def _answers(self, line: str, expected: str) -> Callable[[str], bool]:
        """Which reply lines answer the request `line` whose success reply starts with `expected`."""
        words = line.split()
        if self.protocol < PROTOCOL_VERSION:
            return lambda reply: _starts(reply, expected) or _starts(reply, ERR)  # protocol 1: an ERR names nothing
        if len(words) == 2 and words[0] == "SEND":
            refusal = f"{ERR} {send_echo(words[1])}"
            return lambda reply: _starts(reply, expected) or _starts(reply, refusal)
        # Other requests' refusals name no request, but a SEND's can be told apart: a late one is skipped here too.
        return lambda reply: _starts(reply, expected) or (_starts(reply, ERR) and not is_send_refusal(reply))

    def _send(self, code: int) -> None:
        reply = self.request(f"SEND {code:02X}", retry=code in IDEMPOTENT, expect=f"OK {code:02X}")
        word, _, rest = reply.partition(" ")
        if word == "OK" and rest.strip().upper() == f"{code:02X}":
            return
        if word == ERR:
            if self.protocol >= PROTOCOL_VERSION:
                rest = rest.partition(" ")[2]  # after the echoed code, which `request` matched to this SEND
            raise CommandRefusedError(f"{self.url}: the bridge refused {ir.describe(code)}: {rest or 'no reason'}")
        raise TransmitterError(f"{self.url}: expected 'OK {code:02X}' to SEND {code:02X}, got {reply!r}")

    @property
    def is_emulator(self) -> bool:
        """True when the bridge is the hardware-in-the-loop emulator (its PONG says so)."""
        return self.identity.startswith("robosapien-emulator")

    def close(self) -> None:
        with self._lock:
            self._drop()


def _starts(line: str, head: str) -> bool:
    """Whether `line` is `head`, alone or followed by a space and more."""
    return line == head or line.startswith(head + " ")


def _not_a_bridge(url: str, heard: list[str]) -> str:
    """The open error for a port that answered PING, but not in the bridge's protocol."""
    more = f" and {len(heard) - 1} more line(s)" if len(heard) > 1 else ""
    return (f"{url}: not a RoboSapien bridge (the wrong port or baud rate?): it answered PING with {heard[0][:60]!r}"
            f"{more}")


def _pong_or_err(line: str) -> bool:
    return _starts(line, "PONG") or _starts(line, ERR)


class _WriteFailed(Exception):
    """Internal: the request line did not reach the device, so resending it is safe."""


# -- the kernel's LIRC device -------------------------------------------------------------------------------------------
# <linux/lirc.h>: _IOR('i', 0x00, __u32), _IOW('i', 0x11 / 0x13 / 0x15, __u32) and the feature bits.
LIRC_GET_FEATURES = 0x80046900
LIRC_SET_SEND_MODE = 0x40046911
LIRC_SET_SEND_CARRIER = 0x40046913
LIRC_SET_SEND_DUTY_CYCLE = 0x40046915
LIRC_MODE_PULSE = 0x00000002
LIRC_CAN_SEND_PULSE = LIRC_MODE_PULSE
LIRC_CAN_SET_SEND_CARRIER = 0x00000100
LIRC_CAN_SET_SEND_DUTY_CYCLE = 0x00000200


def lirc_frame_bytes(code: int) -> bytes:
    """What a frame is on a LIRC device in pulse mode: the timing list (us, pulse first, odd length) as int32s."""
    timings = ir.encode(code)
    return struct.pack(f"={len(timings)}i", *timings)


class LircDevTransmitter(Transmitter):
    """The kernel's LIRC transmit device (`/dev/lirc0`: a Raspberry Pi's `gpio-ir-tx` overlay, a USB IR dongle),
    written directly as `ir-ctl` does, without lircd.

    Opening checks the device can send pulses, sets the 39.2 kHz carrier (and the duty cycle where the driver has
    one); each command is one write of the frame's pulse/space durations, which the kernel returns from once the frame
    is out. `ioctl` is injectable so a test can stand a file in for the device.
    """

    def __init__(self, path: str, *, duty_cycle: int = 33, retries: int = 1, url: str = "",
                 ioctl: Callable[[int, int, bytes], bytes] | None = None) -> None:
        # The kernel blocks in write() until the frame is out: the link's time-outs mean nothing here.
        self.url = url or f"lirc-dev://{path}"
        self.path, self.duty_cycle, self.retries = path, duty_cycle, retries
        if ioctl is None:
            try:
                import fcntl
            except ImportError:  # pragma: no cover - Windows
                raise platform_error("lirc-dev:// (the kernel's LIRC device)", "fcntl (Linux)") from None
            ioctl = fcntl.ioctl
        self._ioctl = ioctl
        self._lock = threading.Lock()
        self._fd: int | None = None
        self.closed = False
        self._open()

    def _call(self, request: int, value: int | None = None) -> int:
        arg = struct.pack("=I", 0 if value is None else value)
        return struct.unpack("=I", self._ioctl(self._fd, request, arg))[0]

    def _open(self) -> None:
        try:
            self._fd = os.open(self.path, os.O_WRONLY | getattr(os, "O_CLOEXEC", 0))
        except OSError as e:
            raise DeviceLostError(f"{self.url}: cannot open the LIRC device {self.path!r}: {e.strerror} (is the "
                                  "gpio-ir-tx overlay loaded, and may this user write to it?)") from e
        try:
            features = self._call(LIRC_GET_FEATURES)
            if not features & LIRC_CAN_SEND_PULSE:
                raise DeviceLostError(f"{self.url}: {self.path} cannot transmit (a receive-only LIRC device? "
                                      "a Pi's transmitter is usually the gpio-ir-tx one)")
            self._call(LIRC_SET_SEND_MODE, LIRC_MODE_PULSE)
            if features & LIRC_CAN_SET_SEND_CARRIER:
                self._call(LIRC_SET_SEND_CARRIER, ir.CARRIER_HZ)
            else:
                log.warning("%s: the driver has a fixed carrier; the RoboSapien expects %d Hz", self.url, ir.CARRIER_HZ)
            if features & LIRC_CAN_SET_SEND_DUTY_CYCLE:
                self._call(LIRC_SET_SEND_DUTY_CYCLE, self.duty_cycle)
        except OSError as e:
            self._drop()
            if e.errno in (errno.ENOTTY, errno.EINVAL):
                raise DeviceLostError(f"{self.url}: {self.path} is not a LIRC device ({e.strerror})") from e
            raise DeviceLostError(f"{self.url}: setting up {self.path} failed: {e.strerror}") from e
        except DeviceLostError:
            self._drop()
            raise

    def _drop(self) -> None:
        if self._fd is not None:
            try:
                os.close(self._fd)
            except OSError:
                pass
        self._fd = None

    def _send(self, code: int) -> None:
        frame = lirc_frame_bytes(code)
        with self._lock:
            if self.closed:
                raise DeviceLostError(f"{self.url}: transmitter is closed")
            for attempt in range(self.retries + 1):
                try:
                    if self._fd is None:
                        self._open()
                    written = os.write(self._fd, frame)
                    if written != len(frame):
                        raise TransmitterError(f"{self.url}: the device took {written} of {len(frame)} bytes of "
                                               f"{ir.describe(code)}")
                    return
                except OSError as e:
                    self._drop()
                    # A failed write may have sent part of the frame: only idempotent codes are sent again.
                    if code not in IDEMPOTENT or attempt == self.retries:
                        raise DeviceLostError(f"{self.url}: writing {ir.describe(code)} failed: {e.strerror}") from e
                except DeviceLostError:
                    if code not in IDEMPOTENT or attempt == self.retries:
                        raise
                log.warning("%s: retrying %s", self.url, ir.describe(code))

    def close(self) -> None:
        with self._lock:
            self.closed = True
            self._drop()


# -- URL selection ------------------------------------------------------------------------------------------------
def _params(scheme: str, query: str, allowed: dict[str, Callable[[str, str], Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in parse_qsl(query, keep_blank_values=True, strict_parsing=False):
        if key not in allowed:
            expected = f"expected one of {', '.join(sorted(allowed))}" if allowed else "it takes none"
            raise ConfigError(f"{scheme} URL: unknown parameter {key!r}; {expected}")
        if key in out:
            raise ConfigError(f"{scheme} URL: parameter {key!r} given twice")
        out[key] = allowed[key](f"{scheme} URL parameter {key!r}", value)
    return out


# What a link's seconds (timeout, retry_delay, boot_wait, repeat) may be: from a millisecond, the finest time-out
# OpenCV's captures take (in whole milliseconds; the overhead tracker's timeout shares the bound), to an hour. Longer
# is a typo, and a huge one overflowed the clock's deadline arithmetic. Reconnect tries are bounded likewise.
SECONDS_MIN, SECONDS_MAX = 0.001, 3600.0
RETRIES_MAX = 100


def seconds(field: str, value: str) -> float:
    """`value` as seconds in [SECONDS_MIN, SECONDS_MAX], or ConfigError naming `field`."""
    expected = f"expected seconds in [{SECONDS_MIN:g}, {SECONDS_MAX:g}], got {value!r}"
    try:
        x = float(value)
    except ValueError:
        raise ConfigError(f"{field}: {expected}") from None
    if not SECONDS_MIN <= x <= SECONDS_MAX:  # nan fails too
        raise ConfigError(f"{field}: {expected}")
    return x


def _count(field: str, value: str) -> int:
    expected = f"expected a whole number in [0, {RETRIES_MAX}], got {value!r}"
    try:
        n = int(value)
    except ValueError:
        raise ConfigError(f"{field}: {expected}") from None
    if not 0 <= n <= RETRIES_MAX:
        raise ConfigError(f"{field}: {expected}")
    return n


def _baud(field: str, value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        n = -1
    if n not in BRIDGE_BAUD_RATES:
        raise ConfigError(f"{field}: expected one of {', '.join(map(str, BRIDGE_BAUD_RATES))}, got {value!r}")
    return n


def _name(field: str, value: str) -> str:
    if not value or not value.replace("_", "").replace("-", "").isalnum():
        raise ConfigError(f"{field}: expected a LIRC remote name (letters, digits, _ or -), got {value!r}")
    return value


def _duty(field: str, value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        n = -1
    if not 1 <= n <= 100:
        raise ConfigError(f"{field}: expected a percentage 1..100, got {value!r}")
    return n


# The link settings, declared once with how a URL's value is read: every backend is opened with those it has, from
# its URL or from keywords (`open_transmitter`, `make_robot_env`).
LINK = {"timeout": seconds, "retries": _count, "retry_delay": seconds, "boot_wait": seconds}
LINK_KW = tuple(LINK)
# Each scheme's URL parameters: a bridge link has them all, lircd no boot (it is up or not), the kernel's device only
# its write retries, and a dry run none.
URL_PARAMS: dict[str, dict[str, Callable[[str, str], Any]]] = {
    "serial": {"baud": _baud, **LINK},
    "socket": dict(LINK),
    "rfc2217": {"baud": _baud, **LINK},
    "lirc-dev": {"duty_cycle": _duty, "retries": _count},
    "lirc": {"remote": _name, **{k: LINK[k] for k in ("timeout", "retries", "retry_delay")}},
    "dry": {},
}
SCHEMES = tuple(URL_PARAMS)
_EVERY_LINK = {"repeat": seconds}  # how the executor holds a command, whatever carries it (Transmitter.repeat_every_s)


def _scheme_params(scheme: str, query: str) -> dict[str, Any]:
    return _params(scheme, query, {**URL_PARAMS[scheme], **_EVERY_LINK})


def parse_url(url: str) -> tuple[str, str | tuple[str, int], dict[str, Any]]:
    """Split a transmitter URL into (scheme, address, parameters), validating each; ConfigError names the field.

    For `serial`, `socket` and `rfc2217` the address is what pyserial's `serial_for_url` opens."""
    if not isinstance(url, str) or not url:
        raise ConfigError(f"transmitter URL: expected a string such as 'serial:///dev/ttyUSB0', got {url!r}")
    parts = urlsplit(url)
    scheme = parts.scheme.lower()
    if scheme == "dry":
        return scheme, "", _scheme_params(scheme, parts.query)
    if scheme == "serial":
        if parts.netloc and not parts.path:
            port = parts.netloc  # serial://COM3 (Windows)
        elif parts.netloc or not parts.path:
            raise ConfigError(f"serial URL {url!r}: the device path (or COM port) goes after 'serial://', e.g. "
                              "serial:///dev/ttyUSB0 or serial://COM3")
        else:
            port = parts.path
        return scheme, port, _scheme_params(scheme, parts.query)
    if scheme in ("socket", "rfc2217"):
        try:
            host, port_number = parts.hostname, parts.port
        except ValueError as e:
            raise ConfigError(f"{scheme} URL {url!r}: port: {e}") from None
        if not host or port_number is None or parts.path not in ("", "/"):
            raise ConfigError(f"{scheme} URL {url!r}: expected {scheme}://HOST:PORT, e.g. {scheme}://192.168.4.1:7777")
        return scheme, f"{scheme}://{parts.netloc}", _scheme_params(scheme, parts.query)
    if scheme == "lirc-dev":
        if parts.netloc or not parts.path:
            raise ConfigError(f"lirc-dev URL {url!r}: the device path goes after 'lirc-dev://', e.g. "
                              "lirc-dev:///dev/lirc0")
        return scheme, parts.path, _scheme_params(scheme, parts.query)
    if scheme == "lirc":
        params = _scheme_params(scheme, parts.query)
        if parts.netloc:
            try:
                host, port = parts.hostname, parts.port
            except ValueError as e:
                raise ConfigError(f"lirc URL {url!r}: port: {e}") from None
            if not host or port is None:
                raise ConfigError(f"lirc URL {url!r}: a TCP address needs host and port, e.g. lirc://localhost:8765")
            return scheme, (host, port), params
        if not parts.path:
            raise ConfigError(f"lirc URL {url!r}: the socket path goes after 'lirc://', e.g. lirc:///var/run/lirc/lircd")
        return scheme, parts.path, params
    raise ConfigError(f"transmitter URL {url!r}: scheme: expected one of {', '.join(SCHEMES)}, got {parts.scheme!r}"
                      f"{_did_you_mean(url)}")


def _did_you_mean(url: str) -> str:
    """A hint for a device or address given without its scheme (/dev/ttyUSB0, COM3, 192.168.4.1:7777)."""
    if url.startswith("/"):
        return f" (did you mean {'lirc-dev' if 'lirc' in url else 'serial'}://{url}?)"
    if re.fullmatch(r"(?i)com\d+", url):
        return f" (did you mean serial://{url}?)"
    if re.fullmatch(r"[\w.-]+:\d+", url):
        return f" (did you mean socket://{url}, the Wi-Fi bridge?)"
    return ""


def open_transmitter(url: str, **overrides: Any) -> Transmitter:
    """Open the transmitter a URL names; keyword overrides (e.g. `timeout=0.5`) win over URL parameters.

    A link setting (LINK_KW) that the URL's backend has no use for (a dry run's time-out, lircd's boot wait) is
    dropped, so that code written for one URL runs with another; other keywords go to the backend (a dry run's
    `clock`)."""
    scheme, address, params = parse_url(url)
    params.update({k: v for k, v in overrides.items() if k not in LINK or k in URL_PARAMS[scheme]})
    repeat = params.pop("repeat", None)
    tx: Transmitter
    if scheme == "dry":
        tx = DryTransmitter(url, **params)
    elif scheme in ("serial", "socket", "rfc2217"):
        tx = SerialTransmitter(str(address), url=url, **params)
    elif scheme == "lirc-dev":
        tx = LircDevTransmitter(str(address), url=url, **params)
    else:
        tx = LircTransmitter(address, url=url, **params)
    tx.repeat_every_s = repeat
    return tx
