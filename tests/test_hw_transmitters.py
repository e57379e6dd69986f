"""Transmitters: URL selection, LIRC against a local lircd-protocol server, the serial bridge protocol over a pty."""

from __future__ import annotations

import os
import re
import select
import socket
import threading
import time
import tty
from collections.abc import Callable
from pathlib import Path

import pytest

from tasks.hardware import ir
from tasks.hardware.errors import (
    CommandRefusedError,
    ConfigError,
    DeviceLostError,
    TransmitterError,
    TransmitTimeoutError,
    UnknownCommandError,
)
from tasks.hardware.transmitters import (
    PROTOCOL_VERSION,
    SKETCH,
    DryTransmitter,
    LircTransmitter,
    SerialTransmitter,
    open_transmitter,
    parse_url,
)

LIRCD_CONF = Path(ir.__file__).parent / "lircd" / "robosapien.lircd.conf"


# -- URLs ----------------------------------------------------------------------------------------------------------
def test_url_selection():
    assert parse_url("lirc:///var/run/lirc/lircd") == ("lirc", "/var/run/lirc/lircd", {})
    assert parse_url("lirc:///run/lircd?remote=RS2&timeout=1.5") == ("lirc", "/run/lircd",
                                                                       {"remote": "RS2", "timeout": 1.5})
    assert parse_url("lirc://localhost:8765") == ("lirc", ("localhost", 8765), {})
    assert parse_url("serial:///dev/ttyUSB0?baud=115200") == ("serial", "/dev/ttyUSB0", {"baud": 115200})
    assert parse_url("dry:")[0] == "dry"
    assert isinstance(open_transmitter("dry:"), DryTransmitter)


@pytest.mark.parametrize("url, field", [
    ("serial:///dev/ttyUSB0?baud=12345", "'baud'"),
    ("serial:///dev/ttyUSB0?baud=fast", "'baud'"),
    ("serial:///dev/ttyUSB0?bud=115200", "'bud'"),
    ("serial:///dev/ttyUSB0?timeout=-1", "'timeout'"),
    ("serial:///dev/ttyUSB0?retries=two", "'retries'"),
    ("serial:///dev/ttyUSB0?baud=9600&baud=115200", "'baud' given twice"),
    ("serial://dev/ttyUSB0", "device path"),
    ("lirc:///run/lircd?remote=a b", "'remote'"),
    ("lirc:///run/lircd?timeout=0", "'timeout'"),
    # Bounded: 1e10 s overflowed the clock's deadline arithmetic (a traceback), and an hour is already no time-out.
    ("socket://127.0.0.1:1?timeout=1e10", "'timeout': expected seconds in [0.001, 3600], got '1e10'"),
    ("serial:///dev/ttyUSB0?timeout=0.0001", "'timeout': expected seconds in [0.001, 3600]"),
    ("serial:///dev/ttyUSB0?retry_delay=1e10", "'retry_delay': expected seconds in [0.001, 3600]"),
    ("serial:///dev/ttyUSB0?boot_wait=nan", "'boot_wait': expected seconds in [0.001, 3600]"),
    ("dry:?repeat=7200", "'repeat': expected seconds in [0.001, 3600]"),
    ("serial:///dev/ttyUSB0?retries=101", "'retries': expected a whole number in [0, 100], got '101'"),
    ("lirc-dev:///dev/lirc0?retries=-1", "'retries': expected a whole number in [0, 100]"),
    ("lirc://", "socket path"),
    ("lirc://localhost", "host and port"),
    ("usb:///dev/ttyUSB0", "scheme"),
    ("dry:?x=1", "'x'"),
    ("", "expected a string"),
])
def test_bad_urls_name_the_field(url, field):
    with pytest.raises(ValueError, match=re.escape(field)):
        open_transmitter(url)


def test_send_with_a_huge_timeout_is_one_line_naming_it(capsys):
    from tasks.hardware.cli import main

    assert main(["send", "stop", "--robot", "socket://127.0.0.1:1?timeout=1e10"]) == 2
    err = capsys.readouterr().err
    assert err == ("error: socket URL parameter 'timeout': expected seconds in [0.001, 3600], got '1e10'\n"), err


def test_dry_records_and_refuses_unknown_commands():
    tx = DryTransmitter()
    with tx:
        tx.send("walk_forward")
        tx.send("stop")
        with pytest.raises(UnknownCommandError, match="dance"):
            tx.send("dance")
        tx.send(0xEF)  # raw codes go out too
        tx.send(0xC4)
        with pytest.raises(UnknownCommandError, match="0x7f"):
            tx.send(0x7F)
    assert tx.sent == ["walk_forward", "stop", "noop", "0xc4"]
    with pytest.raises(DeviceLostError, match="closed"):
        tx.send("stop")


# -- LIRC --------------------------------------------------------------------------------------------------------------
def _lirc_keys() -> dict[str, set[str]]:
    text = LIRCD_CONF.read_text()
    name = re.search(r"^\s*name\s+(\S+)", text, re.M).group(1)
    block = text.split("begin codes")[1].split("end codes")[0]
    return {name: {line.split()[0] for line in block.splitlines() if line.split()}}


class FakeLircd:
    """A Unix-socket server speaking lircd's reply protocol, loaded with the shipped remote definition."""

    def __init__(self, path: str, *, remotes: dict[str, set[str]], delay: Callable[[str], float] = lambda c: 0.0):
        self.path, self.remotes, self.delay = path, remotes, delay
        self.commands: list[str] = []
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.bind(path)
        self.sock.listen(4)
        self.sock.settimeout(0.1)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _reply(self, command: str) -> bytes:
        words = command.split()
        ok, data = True, []
        if words[0] == "SEND_ONCE":
            remote, key = words[1], words[2]
            if remote not in self.remotes:
                ok, data = False, [f'unknown remote: "{remote}"']
            elif key not in self.remotes[remote]:
                ok, data = False, [f'unknown command: "{key}"']
        else:
            ok, data = False, [f'unknown directive: "{words[0]}"']
        lines = ["BEGIN", command, "SUCCESS" if ok else "ERROR"]
        if data:
            lines += ["DATA", str(len(data)), *data]
        lines.append("END")
        return ("\n".join(lines) + "\n").encode()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            threading.Thread(target=self._client, args=(conn,), daemon=True).start()

    def _client(self, conn: socket.socket) -> None:
        buf = b""
        with conn:
            while not self._stop.is_set():
                try:
                    data = conn.recv(1024)
                except OSError:
                    return
                if not data:
                    return
                buf += data
                while b"\n" in buf:
                    raw, buf = buf.split(b"\n", 1)
                    command = raw.decode().strip()
                    self.commands.append(command)
                    time.sleep(self.delay(command))
                    if self._stop.is_set():
                        return
                    try:
                        conn.sendall(self._reply(command))
                    except OSError:  # the client gave up on a late reply
                        return

    def close(self) -> None:
        self._stop.set()
        self.sock.close()
        self.thread.join(1)


@pytest.fixture
def lircd(tmp_path):
    server = FakeLircd(str(tmp_path / "lircd"), remotes=_lirc_keys())
    yield server
    server.close()


def test_lirc_sends_every_command_as_send_once(lircd):
    with open_transmitter(f"lirc://{lircd.path}") as tx:
        assert isinstance(tx, LircTransmitter)
        for name in ir.COMMANDS:
            tx.send(name)
    assert lircd.commands == [f"SEND_ONCE ROBOSAPIEN {name} 0" for name in ir.COMMANDS]


def test_every_backend_takes_every_link_keyword(lircd, tmp_path):
    """The link settings are make_robot_env's keywords whatever the URL: a backend drops those it has no use for."""
    from tasks.hardware import make_robot_env
    from tasks.hardware.errors import exit_status
    from tasks.hardware.transmitters import LINK_KW, LircDevTransmitter
    from tests.test_hw_links import FakeLircIoctl

    link = dict(zip(LINK_KW, (0.5, 1, 0.01, 0.2), strict=True))
    dev = tmp_path / "lirc0"
    dev.write_bytes(b"")
    with open_transmitter(f"lirc://{lircd.path}", **link) as tx:
        assert isinstance(tx, LircTransmitter) and (tx.timeout, tx.retries, tx.retry_delay) == (0.5, 1, 0.01)
    with open_transmitter(f"lirc-dev://{dev}", ioctl=FakeLircIoctl(), **link) as tx:
        assert isinstance(tx, LircDevTransmitter) and tx.retries == 1
    assert isinstance(open_transmitter("dry:", **link), DryTransmitter)
    with pytest.raises(DeviceLostError, match="cannot connect to lircd") as info:  # not a TypeError for boot_wait
        make_robot_env(f"lirc://{tmp_path}/nowhere", boot_wait=3, retries=0)
    assert exit_status(info.value) == 3


def test_lirc_refusal_is_command_refused(lircd):
    with open_transmitter(f"lirc://{lircd.path}?remote=OTHER") as tx:
        with pytest.raises(CommandRefusedError, match='unknown remote: "OTHER"'):
            tx.send("stop")


def test_lirc_daemon_not_running(tmp_path):
    with pytest.raises(DeviceLostError, match="cannot connect to lircd"):
        open_transmitter(f"lirc://{tmp_path}/nothing?retries=0")


def test_lirc_timeout_retries_stop_but_not_walking(tmp_path):
    slow = {"n": 0}

    def delay(command: str) -> float:
        slow["n"] += 1
        return 0.5 if slow["n"] in (1, 3) else 0.0  # the first STOP and the first walk_forward are late

    server = FakeLircd(str(tmp_path / "lircd"), remotes=_lirc_keys(), delay=delay)
    try:
        with LircTransmitter(server.path, timeout=0.2, retries=2, retry_delay=0.01) as tx:
            tx.send("stop")  # late reply, retried on a fresh connection
            with pytest.raises(TransmitTimeoutError, match="walk_forward"):
                tx.send("walk_forward")
        time.sleep(0.6)
        assert server.commands.count("SEND_ONCE ROBOSAPIEN stop 0") == 2
        assert server.commands.count("SEND_ONCE ROBOSAPIEN walk_forward 0") == 1
    finally:
        server.close()


def test_lirc_lost_daemon(tmp_path):
    server = FakeLircd(str(tmp_path / "lircd"), remotes=_lirc_keys())
    tx = LircTransmitter(server.path, timeout=0.3, retries=1, retry_delay=0.01)
    tx.send("stop")
    server.close()
    os.unlink(server.path)
    with pytest.raises(DeviceLostError):
        tx.send("stop")
    tx.close()


# -- serial bridge over a pty ---------------------------------------------------------------------------------------
class FakeBridge:
    """The far end of a pty: answers each request line with `script(line)` (None = no answer)."""

    def __init__(self, script: Callable[[str], str | list[str] | None]):
        self.script = script
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.lines: list[str] = []
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.master], [], [], 0.02)
                if not ready:
                    continue
                buf += os.read(self.master, 1024)
            except OSError:
                return
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                line = raw.decode().strip()
                self.lines.append(line)
                reply = self.script(line)
                for r in [reply] if isinstance(reply, str) else reply or []:
                    os.write(self.master, (r + "\r\n").encode())

    def close(self) -> None:
        self._stop.set()
        self.thread.join(1)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


def bridge_script(line: str) -> str | list[str] | None:
    if line == "PING":
        return ["# booting", "PONG robosapien-ir-bridge 2"]
    if line.startswith("SEND "):
        code = int(line[5:], 16)
        return f"OK {code:02X}" if code != 0x88 else "ERR 88 ir-led-fault"
    return "ERR unknown-request"


@pytest.fixture
def bridge():
    b = FakeBridge(bridge_script)
    yield b
    b.close()


def test_serial_protocol_acknowledged(bridge):
    with open_transmitter(f"serial://{bridge.path}?baud=115200&timeout=1") as tx:
        assert isinstance(tx, SerialTransmitter)
        assert tx.identity == "robosapien-ir-bridge 2" and not tx.is_emulator and tx.protocol == PROTOCOL_VERSION
        tx.send("walk_forward")
        tx.send("stop")
    assert bridge.lines == ["PING", "SEND 86", "SEND 8E"]


def test_serial_refusal_names_the_reason(bridge):
    with open_transmitter(f"serial://{bridge.path}") as tx:
        with pytest.raises(CommandRefusedError, match=r"turn_left \(0x88\): ir-led-fault$"):  # the echo is not the reason
            tx.send("turn_left")


def test_serial_late_refusal_of_an_earlier_send_is_not_taken_for_the_next_ones(caplog):
    # SEND 86 times out on a slow link; the bridge's refusal of it comes in only after the host has sent SEND 8E,
    # just before 8E's own acknowledgement. It names 86, so STOP is acknowledged, not refused.
    def script(line: str) -> str | list[str] | None:
        if line == "PING":
            return "PONG robosapien-ir-bridge 2"
        return {"SEND 86": None, "SEND 8E": ["ERR 86 ir-led-fault", "OK 8E"]}[line]

    b = FakeBridge(script)
    try:
        with SerialTransmitter(b.path, timeout=0.3, retries=0) as tx:
            with pytest.raises(TransmitTimeoutError, match="SEND 86"):
                tx.send("walk_forward")
            tx.send("stop")
        assert b.lines == ["PING", "SEND 86", "SEND 8E"]
        assert "ignoring stale reply 'ERR 86 ir-led-fault'" in caplog.text
    finally:
        b.close()


def test_serial_refusal_answers_only_the_send_it_names():
    # A late refusal of 86 and then 88's own: the command is refused for its own reason.
    b = FakeBridge(lambda line: "PONG robosapien-ir-bridge 2" if line == "PING" else ["ERR 86 late", "ERR 88 asleep"])
    try:
        with SerialTransmitter(b.path, timeout=0.3) as tx:
            with pytest.raises(CommandRefusedError, match=r"turn_left \(0x88\): asleep$"):
                tx.send("turn_left")
    finally:
        b.close()


def test_serial_other_requests_skip_a_late_send_refusal():
    replies = {"PING": "PONG robosapien-emulator 2 speedup=1", "PERCEIVE": ["ERR 8E late", "ERR ? late", "MEAS {}"],
               "RESET x": "ERR syntax: RESET <task> <episode>"}
    b = FakeBridge(lambda line: replies[line])
    try:
        with SerialTransmitter(b.path, timeout=0.3) as tx:
            assert tx.request("PERCEIVE", expect="MEAS") == "MEAS {}"
            # other requests' refusals name no request, and still answer
            assert tx.request("RESET x", expect="OK RESET") == "ERR syntax: RESET <task> <episode>"
    finally:
        b.close()


@pytest.mark.parametrize("identity, what", [("robosapien-ir-bridge 1", "speaks protocol 1"),
                                            ("x", "names no protocol version ('x'), taken for protocol 1")])
def test_serial_protocol_1_bridge_still_works_and_warns_once(identity, what, caplog):
    # The sketch before coded refusals: a refused SEND gets a bare "ERR <reason>", which still answers.
    def script(line: str) -> str:
        if line == "PING":
            return f"PONG {identity}"
        return "ERR ir-led-fault" if line == "SEND 88" else f"OK {line[5:]}"

    b = FakeBridge(script)
    try:
        with SerialTransmitter(b.path, timeout=0.3) as tx:
            assert tx.protocol == 1
            tx.send("stop")
            with pytest.raises(CommandRefusedError, match=r"turn_left \(0x88\): ir-led-fault$"):
                tx.send("turn_left")
            tx._drop()  # a reconnect handshakes again, and does not warn again
            tx.send("stop")
        assert b.lines == ["PING", "SEND 8E", "SEND 88", "PING", "SEND 8E"]
        warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING" and "protocol" in r.getMessage()]
        assert len(warnings) == 1 and "\n" not in warnings[0]
        assert what in warnings[0] and f"re-flash {SKETCH} for protocol {PROTOCOL_VERSION}" in warnings[0]
    finally:
        b.close()


def test_serial_newer_protocol_is_refused_before_anything_is_sent():
    b = FakeBridge(lambda line: "PONG robosapien-ir-bridge 3")
    try:
        with pytest.raises(ConfigError, match="the bridge speaks protocol 3 .* and this host protocol 2: update") \
                as info:
            open_transmitter(f"serial://{b.path}?timeout=0.3")
        assert "\n" not in str(info.value) and b.lines == ["PING"]
    finally:
        b.close()


def test_serial_skips_stale_replies():
    # A reply to an interrupted earlier request arrives first; it must not acknowledge this one.
    b = FakeBridge(lambda line: "PONG x" if line == "PING" else ["OK 86", "OK 8E"] if line == "SEND 8E" else "OK 00")
    try:
        with open_transmitter(f"serial://{b.path}?timeout=0.3") as tx:
            tx.send("stop")
            with pytest.raises(TransmitTimeoutError, match="ignored: 'OK 00'"):
                tx.send("walk_forward")
    finally:
        b.close()


def test_serial_garbled_reply():
    b = FakeBridge(lambda line: "PONG x" if line == "PING" else "OK 86 extra")
    try:
        with open_transmitter(f"serial://{b.path}?timeout=0.3") as tx:
            with pytest.raises(TransmitterError, match="expected 'OK 86'"):
                tx.send("walk_forward")
    finally:
        b.close()


def test_serial_no_bridge_firmware():
    b = FakeBridge(lambda line: None)
    try:
        t0 = time.monotonic()
        with pytest.raises(DeviceLostError, match="did not answer PING"):
            SerialTransmitter(b.path, timeout=0.1, boot_wait=0.3)
        assert time.monotonic() - t0 < 3
    finally:
        b.close()


def test_serial_missing_port(tmp_path):
    with pytest.raises(DeviceLostError, match="cannot open serial port"):
        open_transmitter(f"serial://{tmp_path}/ttyUSB9")


def test_serial_timeout_retries_stop_only():
    seen = {"8E": 0, "86": 0}

    def script(line: str) -> str | None:
        if line == "PING":
            return "PONG robosapien-ir-bridge 2"
        code = line.split()[1]
        seen[code] += 1
        return None if seen[code] == 1 else f"OK {code}"  # the first of each is never acknowledged

    b = FakeBridge(script)
    try:
        with SerialTransmitter(b.path, timeout=0.2, retries=2, retry_delay=0.01) as tx:
            tx.send("stop")
            with pytest.raises(TransmitTimeoutError, match="SEND 86.*no reply"):
                tx.send("walk_forward")
        assert seen == {"8E": 2, "86": 1}
    finally:
        b.close()


def test_serial_lost_device_reconnects_with_bounded_retries(bridge):
    tx = SerialTransmitter(bridge.path, timeout=0.3, retries=2, retry_delay=0.02, boot_wait=0.3)
    tx.send("stop")
    bridge.close()  # the pty vanishes: unplugged
    t0 = time.monotonic()
    with pytest.raises(DeviceLostError):
        tx.send("stop")
    assert time.monotonic() - t0 < 5
    tx.close()


def test_serial_reconnects_when_the_device_comes_back(bridge):
    tx = SerialTransmitter(bridge.path, timeout=0.3, retries=3, retry_delay=0.02)
    tx._drop()  # the link broke (as after a read error); the next request reopens and handshakes
    tx.send("stop")
    assert bridge.lines == ["PING", "PING", "SEND 8E"]
    tx.close()


def test_serial_bridge_that_answers_ping_with_an_error():
    b = FakeBridge(lambda line: "ERR not-ready")
    try:
        with pytest.raises(TransmitterError, match="expected PONG to PING, got 'ERR not-ready'"):
            SerialTransmitter(b.path, timeout=0.2, boot_wait=0.3)
        assert 2 <= b.lines.count("PING") <= 6  # asked again while booting, not in a tight loop
    finally:
        b.close()


def test_no_lircd_names_the_socket_error_not_the_socket_object(tmp_path):
    # lirc's own message prints "<socket.socket fd=3, family=1, ...>"; the hobbyist needs the reason and the address.
    from tasks.hardware.transmitters import open_transmitter

    with pytest.raises(DeviceLostError) as e:
        open_transmitter(f"lirc://{tmp_path}/lircd")
    assert "socket.socket" not in str(e.value) and "No such file or directory" in str(e.value)
    with socket.create_server(("127.0.0.1", 0)) as s:
        port = s.getsockname()[1]
    with pytest.raises(DeviceLostError) as e:
        open_transmitter(f"lirc://127.0.0.1:{port}?retries=1")
    assert f"at 127.0.0.1:{port}: Connection refused" in str(e.value) and "host and port" in str(e.value)
