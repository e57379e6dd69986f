"""Transmitter links beyond the pty: TCP (the Wi-Fi bridge), the kernel's LIRC device, and the keep-alive."""

from __future__ import annotations

import errno
import os
import re
import shutil
import struct
import subprocess
import time
from pathlib import Path

import pytest

from tasks.hardware import ir, make_robot_env, transmitters
from tasks.hardware.emulator import Emulator, TcpServer, _LineServer
from tasks.hardware.errors import CommandRefusedError, ConfigError, DeviceLostError, exit_status
from tasks.hardware.executor import ACTIONS, HOLD_S, ActionExecutor
from tasks.hardware.transmitters import (
    BRIDGE_NAME,
    EMULATOR_NAME,
    LIRC_CAN_SEND_PULSE,
    LIRC_CAN_SET_SEND_CARRIER,
    LIRC_GET_FEATURES,
    LIRC_SET_SEND_CARRIER,
    LIRC_SET_SEND_MODE,
    NO_CODE,
    PROTOCOL_VERSION,
    DryTransmitter,
    LircDevTransmitter,
    SerialTransmitter,
    is_send_refusal,
    open_transmitter,
    parse_url,
    protocol_version,
    send_echo,
)

SKETCH = Path(ir.__file__).parent / "firmware" / "robosapien_ir_bridge" / "robosapien_ir_bridge.ino"


class Steps:
    """A stand-in simulation that only records the actions it is asked to run."""

    def __init__(self) -> None:
        self.actions: list[int] = []

    def reset(self, task: str, episode: int) -> None:
        self.actions.clear()

    def step(self, action: int) -> None:
        self.actions.append(action)

    def measurement(self):  # pragma: no cover - not asked here
        raise AssertionError("no perception in these tests")


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class SleepingClock(FakeClock):
    def sleep(self, dt: float) -> None:
        self.now += dt


# -- URLs ----------------------------------------------------------------------------------------------------------
def test_urls_for_serial_for_url():
    assert parse_url("serial://COM3") == ("serial", "COM3", {})
    assert parse_url("serial://COM12?baud=9600") == ("serial", "COM12", {"baud": 9600})
    assert parse_url("socket://192.168.4.1:7777?timeout=1") == ("socket", "socket://192.168.4.1:7777", {"timeout": 1.0})
    assert parse_url("lirc-dev:///dev/lirc0?duty_cycle=50") == ("lirc-dev", "/dev/lirc0", {"duty_cycle": 50})


@pytest.mark.parametrize("url, field", [
    ("ftp://nowhere", "scheme: expected one of serial, socket, rfc2217, lirc-dev, lirc, dry, got 'ftp'"),
    ("socket://host", "socket://HOST:PORT"),
    ("socket://host:99999", "port"),
    ("socket://host:7777?baud=9600", "'baud'"),
    ("lirc-dev://dev/lirc0", "device path"),
    ("lirc-dev:///dev/lirc0?duty_cycle=0", "'duty_cycle'"),
])
def test_bad_urls_are_bad_input(url, field):
    with pytest.raises(ConfigError, match=field.replace("?", r"\?").replace("(", r"\(")) as info:
        open_transmitter(url)
    assert exit_status(info.value) == 2
    assert "\n" not in str(info.value)


def test_factory_turns_a_bad_url_into_one_line():
    with pytest.raises(ConfigError, match="scheme") as info:
        make_robot_env("ftp://nowhere")
    assert exit_status(info.value) == 2


def test_factory_missing_device_is_a_hardware_fault(tmp_path):
    with pytest.raises(DeviceLostError, match="ttyNOPE") as info:
        make_robot_env(f"serial://{tmp_path}/ttyNOPE", boot_wait=0.2)
    assert exit_status(info.value) == 3


# -- socket:// (an ESP32 Wi-Fi bridge, here the emulator on a loopback port) ------------------------------------------
def test_socket_bridge_over_tcp():
    emulator = Emulator(Steps(), speedup=1.0)
    with TcpServer(emulator) as server:
        assert server.url.startswith("socket://127.0.0.1:")
        with open_transmitter(f"{server.url}?timeout=1") as tx:
            assert isinstance(tx, SerialTransmitter) and tx.is_emulator
            tx.send("walk_forward")
            tx.send("stop")
            tx.send(0xEF)  # a raw code goes out as it is
            with pytest.raises(CommandRefusedError, match=r"refused 0xc4: not-emulated \(no table entry\)$"):
                tx.send(0xC4)
    assert [line for line in emulator.received if line.startswith("SEND")] == ["SEND 86", "SEND 8E", "SEND EF",
                                                                                 "SEND C4"]


def test_emulator_send_refusals_echo_the_code():
    emu = Emulator(Steps(), speedup=1.0, sleep=lambda dt: None)
    assert emu.handle("PING")[0] == f"PONG robosapien-emulator {PROTOCOL_VERSION} speedup=1"
    assert protocol_version(emu.handle("PING")[0][5:]) == PROTOCOL_VERSION
    refusals = {
        "SEND 7f": "ERR 7F bad-code outside 80..FF",  # echoed as the sketch does: upper case
        "SEND C4": "ERR C4 not-emulated (no table entry)",
        "SEND zz": "ERR ? syntax SEND needs two hex digits, got zz",
        "SEND 186": "ERR ? syntax SEND needs two hex digits, got 186",
        "SEND ": "ERR ? syntax SEND needs two hex digits, got ",
        "SEND 86 8E": "ERR ? syntax SEND needs two hex digits, got 86 8E",
    }
    for request, reply in refusals.items():
        assert emu.handle(request)[0] == reply and is_send_refusal(reply), request
    assert emu.handle("SEND 86")[0] == "OK 86"
    assert emu.handle("SEND 88")[0].startswith("ERR 88 not-emulated: turn_left while walk_forward is held")
    # other requests' refusals stay bare, and are not taken for a SEND's ("SEND" alone is no SEND to the sketch)
    for request in ("FLY", "RESET training", "SEND", "send 86"):
        assert emu.handle(request)[0].startswith("ERR ") and not is_send_refusal(emu.handle(request)[0])


def test_emulator_failure_on_a_send_echoes_the_code_over_the_wire():
    emulator = Emulator(Steps(), speedup=1.0)

    def broken(code: int) -> None:
        raise RuntimeError("the simulation broke")

    emulator._transmit = broken
    with TcpServer(emulator) as server, open_transmitter(f"{server.url}?timeout=1") as tx:
        with pytest.raises(CommandRefusedError, match="refused stop .*: sim-error RuntimeError: the simulation broke$"):
            tx.send("stop")
        assert server.errors == ["SEND 8E: the simulation broke"]


def test_socket_nobody_listening():
    with TcpServer(Emulator(Steps())) as server:
        url = server.url
    with pytest.raises(DeviceLostError, match="cannot reach the bridge"):
        open_transmitter(f"{url}?boot_wait=0.2&retries=0")


def test_socket_bridge_that_goes_away_is_lost():
    server = TcpServer(Emulator(Steps())).start()
    url = f"{server.url}?timeout=0.5&retries=1&retry_delay=0.05&boot_wait=0.2"
    tx = open_transmitter(url)
    tx.send("stop")
    server.stop()
    with pytest.raises(DeviceLostError):
        tx.send("walk_forward")  # lost while reading the reply
    with pytest.raises(DeviceLostError, match="link lost and 1 reconnects failed: cannot reach the bridge") as info:
        tx.send("stop")  # lost while writing: reconnected, and that failed
    assert str(info.value).count(url) == 1  # the error names the link once
    tx.close()


# -- lirc-dev:// ---------------------------------------------------------------------------------------------------
class FakeLircIoctl:
    """The ioctls of a LIRC transmit device, recorded; a file stands in for the device's writes."""

    def __init__(self, features: int = LIRC_CAN_SEND_PULSE | LIRC_CAN_SET_SEND_CARRIER) -> None:
        self.features = features
        self.calls: list[tuple[int, int]] = []

    def __call__(self, fd: int, request: int, arg: bytes) -> bytes:
        value = struct.unpack("=I", arg)[0]
        self.calls.append((request, value))
        if request == LIRC_GET_FEATURES:
            return struct.pack("=I", self.features)
        return arg


def test_lirc_dev_writes_the_pulse_timings(tmp_path):
    dev = tmp_path / "lirc0"
    dev.write_bytes(b"")
    ioctl = FakeLircIoctl()
    with open_transmitter(f"lirc-dev://{dev}", ioctl=ioctl) as tx:
        assert isinstance(tx, LircDevTransmitter)
        tx.send("walk_forward")
        tx.send(0xEF)
    assert (LIRC_SET_SEND_MODE, 2) in ioctl.calls and (LIRC_SET_SEND_CARRIER, 39200) in ioctl.calls
    # 0x86 = 1000 0110 and 0xEF = 1110 1111, written out from the protocol (8-unit header, gap 1 or 4 units, 1-unit
    # mark, unit 1/1200 s), not from the encoder: 17 native int32s per frame, pulse first.
    h, one, zero, mark = 6667, 3333, 833, 833
    walk = [h] + [x for g in (one, zero, zero, zero, zero, one, one, zero) for x in (g, mark)]
    noop = [h] + [x for g in (one, one, one, zero, one, one, one, one) for x in (g, mark)]
    assert dev.read_bytes() == struct.pack("=17i", *walk) + struct.pack("=17i", *noop)


def test_lirc_dev_fixed_carrier_still_sends(tmp_path, caplog):
    dev = tmp_path / "lirc0"
    dev.write_bytes(b"")
    ioctl = FakeLircIoctl(features=LIRC_CAN_SEND_PULSE)
    with open_transmitter(f"lirc-dev://{dev}", ioctl=ioctl) as tx:
        tx.send("stop")
    assert all(req != LIRC_SET_SEND_CARRIER for req, _ in ioctl.calls) and "fixed carrier" in caplog.text
    assert len(dev.read_bytes()) == 17 * 4


def test_lirc_dev_receive_only_device(tmp_path):
    dev = tmp_path / "lirc0"
    dev.write_bytes(b"")
    with pytest.raises(DeviceLostError, match="cannot transmit"):
        LircDevTransmitter(str(dev), ioctl=FakeLircIoctl(features=0))


def test_lirc_dev_on_something_that_is_not_a_lirc_device(tmp_path):
    # A plain file and a pty answer the LIRC ioctls with ENOTTY, as any non-LIRC device does.
    dev = tmp_path / "lirc0"
    dev.write_bytes(b"")
    with pytest.raises(DeviceLostError, match="not a LIRC device") as info:
        open_transmitter(f"lirc-dev://{dev}")
    assert exit_status(info.value) == 3
    master, slave = os.openpty()
    try:
        with pytest.raises(DeviceLostError, match="not a LIRC device"):
            LircDevTransmitter(os.ttyname(slave))
    finally:
        os.close(master)
        os.close(slave)


def test_lirc_dev_missing_device(tmp_path):
    with pytest.raises(DeviceLostError, match="cannot open the LIRC device"):
        open_transmitter(f"lirc-dev://{tmp_path}/lirc9")


def test_lirc_dev_stop_is_retried_after_a_failed_write(tmp_path, monkeypatch):
    dev = tmp_path / "lirc0"
    dev.write_bytes(b"")
    tx = LircDevTransmitter(str(dev), ioctl=FakeLircIoctl())
    real_write, fails = os.write, [1]

    def flaky(fd: int, data: bytes) -> int:
        if fails:
            fails.pop()
            raise OSError(errno.EIO, "Input/output error")
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", flaky)
    tx.send("stop")  # reopened and sent again: STOP is idempotent
    fails.append(1)
    with pytest.raises(DeviceLostError, match="Input/output error"):
        tx.send("walk_forward")  # part of it may have gone out: never resent
    monkeypatch.setattr(os, "write", real_write)
    tx.close()
    assert len(dev.read_bytes()) == 17 * 4


# -- keeping the robot awake ---------------------------------------------------------------------------------------
def test_emulated_robot_sleeps_and_wakes():
    clock = FakeClock()
    emu = Emulator(Steps(), speedup=1.0, clock=clock, sleep=lambda dt: None)
    emu.sleep_after_s = 100.0
    assert emu.handle("SEND EF")[0] == "OK EF"  # the no-op moves nothing
    clock.now = 150.0
    assert emu.handle("SEND 86")[0].startswith("ERR 86 asleep")
    assert emu.handle("SEND B1")[0] == "OK B1"
    assert emu.handle("SEND 86")[0] == "OK 86"
    assert emu.handle("SEND 8E")[0] == "OK 8E"
    assert emu.handle("SEND A3")[0] == "OK A3" and emu.asleep  # the sleep code
    assert emu.handle("SEND 88")[0].startswith("ERR 88 asleep")


def test_idle_executor_sends_the_keepalive_and_not_while_moving():
    tx = DryTransmitter()
    with ActionExecutor(tx, hold_s=0.6, pause_s=0.0, watchdog_s=None, keepalive_s=0.15, handle_signals=False) as ex:
        ex.execute(0)
        assert tx.sent == ["walk_forward", "stop"]  # nothing between a command and its STOP
        time.sleep(0.5)
        assert ex.keepalives_sent >= 2 and set(tx.sent[2:]) == {"noop"}
    off = DryTransmitter()
    with ActionExecutor(off, watchdog_s=None, keepalive_s=None, handle_signals=False):
        time.sleep(0.3)
    assert off.sent == ["stop"]  # only the one from close()


def test_an_idle_executor_on_a_shared_link_sends_no_keepalive_into_the_others_action():
    """The learner's training and scoring envs share one link to the robot, an executor each: the idle one's
    keep-alive must wait while the other's frames keep the robot awake, not land between its command and STOP."""
    from tasks.hardware import _SharedLink

    a, b = _SharedLink.open("dry:"), _SharedLink.open("dry:")
    inner = a._inner
    try:
        with ActionExecutor(b, watchdog_s=None, keepalive_s=0.15, handle_signals=False) as idle, \
                ActionExecutor(a, hold_s=0.8, pause_s=0.0, watchdog_s=None, keepalive_s=None,
                               handle_signals=False) as busy:
            time.sleep(0.3)  # both idle at first: keep-alives go out
            start = len(inner.sent)
            busy.execute(0)
            during = inner.sent[start:]
            assert during[0] == "walk_forward" and during[-1] == "stop" and "noop" not in during, during
            assert idle.keepalives_sent >= 1
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("keepalive", [True, False])
def test_keepalive_keeps_the_emulated_robot_awake_between_episodes(keepalive):
    # Margins for a loaded machine: the robot sleeps after 1.5 s without a frame, the keep-alive goes every 0.3 s.
    emulator = Emulator(Steps(), speedup=1.0, hold_s=0.3, hold_tolerance=0.9)
    emulator.sleep_after_s = 1.5
    with TcpServer(emulator) as server, open_transmitter(f"{server.url}?timeout=1") as tx, \
            ActionExecutor(tx, hold_s=0.3, pause_s=0.0, watchdog_s=None, keepalive_s=0.3 if keepalive else None,
                           handle_signals=False) as ex:
        ex.execute(2)
        time.sleep(2.5)  # the operator resets the field
        if keepalive:
            ex.execute(3)
            deadline = time.monotonic() + 2  # the emulator runs the action after acknowledging its STOP
            while len(emulator.backend.actions) < 2 and time.monotonic() < deadline:
                time.sleep(0.01)
            assert emulator.backend.actions == [2, 3] and emulator.rejected_holds == 0
        else:
            with pytest.raises(CommandRefusedError, match="asleep"):
                ex.execute(3)
            assert emulator.backend.actions == [2]
    sends = [line for line in emulator.received if line.startswith("SEND")]
    assert ("SEND EF" in sends) == keepalive


def test_a_robot_env_wakes_a_robot_that_fell_asleep_before_it():
    """A robot that stood unattended before the link opened sleeps, and ignores movement without a word (the emulator
    says so): the robot environment and the calibration send wake_up first (`ActionExecutor.wake`)."""
    emulator = Emulator(Steps(), speedup=1.0, hold_s=0.3, hold_tolerance=0.9)
    emulator.sleep_after_s = 0.2
    with TcpServer(emulator) as server, open_transmitter(f"{server.url}?timeout=1") as tx, \
            ActionExecutor(tx, hold_s=0.3, pause_s=0.0, watchdog_s=None, keepalive_s=None,
                           handle_signals=False) as ex:
        time.sleep(0.5)  # the robot waits on the field before the link opens
        with pytest.raises(CommandRefusedError, match="asleep"):
            ex.execute(2)
        ex.wake()
        ex.execute(2)
        deadline = time.monotonic() + 2  # the emulator runs the action after acknowledging its STOP
        while not emulator.backend.actions and time.monotonic() < deadline:
            time.sleep(0.01)
    assert emulator.backend.actions == [2]
    env = make_robot_env("dry:", watchdog_s=None, keepalive_s=None, handle_signals=False)
    try:
        assert env.executor.transmitter.sent == ["wake_up"]  # first, before any episode
    finally:
        env.close()


def test_raw_commands_wait_for_stop():
    tx = DryTransmitter()
    with ActionExecutor(tx, watchdog_s=None, keepalive_s=None, handle_signals=False) as ex:
        ex.send_raw("wake_up")
        ex.send_raw(0xA3)
    assert tx.sent == ["wake_up", "sleep", "stop"]
    assert ir.COMMANDS["wake_up"] == 0xB1


def _define(sketch: str, name: str) -> str:
    found = re.findall(rf'^#define {name} "([^"]*)"$', sketch, re.M)
    assert len(found) == 1, name
    return found[0]


def test_bridge_sketch_agrees_with_the_host():
    # The sketch is not compiled for a board here; its protocol constants are checked against the host's instead.
    sketch = SKETCH.read_text()
    assert "#include <IRremote.hpp>" in sketch and "IrSender.sendRaw(frame, 17, CARRIER_KHZ)" in sketch
    assert f"#define UNIT_US {round(ir.UNIT_US)}" in sketch and "#define CARRIER_KHZ 39" in sketch
    assert "#define BAUD 115200" in sketch
    # The identity and the no-code echo, as the host declares them, spelled once in the code: PONG and the boot banners
    # use the macro, so no stale version can hide in another literal.
    assert SKETCH.as_posix().endswith(transmitters.SKETCH)  # the path the host's re-flash warning names
    identity = _define(sketch, "BRIDGE_IDENTITY")
    assert identity == f"{BRIDGE_NAME} {PROTOCOL_VERSION}" and protocol_version(identity) == PROTOCOL_VERSION
    assert _define(sketch, "NO_CODE") == NO_CODE
    assert f"#define MAX_LINE {transmitters.MAX_LINE}\n" in sketch  # the emulator reads lines as long
    code = re.sub(r"(?m)^\s*//.*$", "", sketch)  # whole-line comments; a literal may hold "//" (socket://)
    assert [lit for lit in re.findall(r'"([^"\n]*)"', code) if BRIDGE_NAME in lit] == [identity]
    assert 'out.println(F("PONG " BRIDGE_IDENTITY));' in code
    assert f"PONG {BRIDGE_NAME} {PROTOCOL_VERSION}" in sketch  # the header's protocol table
    # Every refusal in the SEND branch starts with refuseSend(out, <echo>), which writes "ERR <echo> ".
    send = code.split('strncmp(req, "SEND ", 5) == 0) {', 1)[1].split("sendFrame(code);", 1)[0]
    assert "ERR" not in send and re.findall(r"refuseSend\(out, (\w+)\);", send) == ["NO_CODE", "hex"]
    body = code.split("static void refuseSend(Print &out, const char *echo) {", 1)[1].split("}", 1)[0]
    assert [line.strip() for line in body.strip().splitlines()] == ['out.print(F("ERR "));', "out.print(echo);",
                                                                      "out.print(' ');"]
    assert all(f"defined(ARDUINO_ARCH_{arch})" in sketch for arch in ("AVR", "ESP32", "RP2040"))
    assert "TCCR2A" not in sketch  # no AVR timer registers: the library drives the carrier on every core


# Arduino's Print as far as the sketch's handle() uses it; println ends a line with "\r\n" as on the board.
_ARDUINO_STUB = r"""
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
struct __FlashStringHelper;
#define F(s) (reinterpret_cast<const __FlashStringHelper *>(s))
struct Print {
  std::string text;
  void print(const __FlashStringHelper *s) { text += reinterpret_cast<const char *>(s); }
  void print(const char *s) { text += s; }
  void print(char c) { text += c; }
  void println() { text += "\r\n"; }
  template <typename T> void println(T s) { print(s); println(); }
};
static void sendFrame(uint8_t code) { std::printf("# frame %02X\r\n", code); }
static unsigned long fakeMs = 0;  // Arduino's millis(), set by the test's main
static unsigned long millis() { return fakeMs; }
// Arduino's Stream as far as the sketch's feed() uses it: the bytes of one read from the wire.
struct Stream {
  const char *data = "";
  std::size_t len = 0, pos = 0;
  int available() { return static_cast<int>(len - pos); }
  int read() { return pos < len ? static_cast<unsigned char>(data[pos++]) : -1; }
};
"""
_ARDUINO_MAIN = r"""
int main() {
  char line[256];
  while (std::fgets(line, sizeof line, stdin)) {
    line[std::strcspn(line, "\n")] = '\0';
    Print out;
    handle(line, out);
    std::fputs(out.text.c_str(), stdout);
  }
}
"""


# The sketch's line reader (feed) around its handler, fed one byte per read as a slow serial line delivers them: after
# each '\n' a marker line (never a reply: those end in "\r\n") ends the answer to that line.
_FEED_MAIN = r"""
int main() {
  std::string input;
  for (int c; (c = std::getchar()) != EOF;) input += static_cast<char>(c);
  LineReader reader;
  for (char byte : input) {
    Stream in;
    in.data = &byte;
    in.len = 1;
    Print out;
    feed(reader, in, out);
    std::fwrite(out.text.data(), 1, out.text.size(), stdout);
    if (byte == '\n') std::fputs("-- next\n", stdout);
  }
}
"""
_NEXT = b"-- next\n"
needs_gxx = pytest.mark.skipif(shutil.which("g++") is None, reason="no C++ compiler")


def _compile_sketch(tmp_path: Path, main: str, *, upto: str) -> Path:
    """The sketch's code from hexDigit up to `upto`, with its protocol defines and line buffer, compiled for this
    machine against stand-ins for Arduino's Print and Stream, with `main`; returns the executable."""
    sketch = SKETCH.read_text()
    defines = "\n".join(f'#define {name} "{_define(sketch, name)}"' for name in ("BRIDGE_IDENTITY", "NO_CODE"))
    limits = re.findall(r"^#define (?:MAX_LINE|WALK_CODES|STOP_CODE|FAILSAFE_MS) .*$", sketch, re.M)
    [reader] = re.findall(r"^struct LineReader \{$.*?^\};$", sketch, re.M | re.S)
    code = "static int hexDigit" + sketch.split("static int hexDigit", 1)[1].split(upto, 1)[0]
    return _gxx(tmp_path / "bridge", [_ARDUINO_STUB, defines, *limits, reader, code, main])


def _gxx(binary: Path, parts: list[str]) -> Path:
    """`parts`, one after another, compiled for this machine (warnings are errors) into `binary`."""
    source = binary.with_suffix(".cpp")
    source.write_text("\n".join(parts))
    subprocess.run(["g++", "-std=c++17", "-Wall", "-Werror", "-o", str(binary), str(source)], check=True,
                   capture_output=True, timeout=120)
    return binary


@needs_gxx
def test_bridge_sketch_replies_as_the_host_reads_them(tmp_path):
    # The sketch's request handler (hexDigit, refuseSend, handle), compiled for this machine against a stand-in for
    # Arduino's Print, answers the protocol's requests; the replies are read with the host's own rules.
    bridge = _compile_sketch(tmp_path, _ARDUINO_MAIN, upto="static void feed")
    requests = ["PING", "SEND 86", "SEND 8e", "SEND 7F", "SEND zz", "SEND 8", "SEND 186", "SEND ", "FLY"]
    run = subprocess.run([str(bridge)], input="\n".join(requests) + "\n", capture_output=True, text=True, timeout=10,
                         check=True)
    replies = [line for line in run.stdout.splitlines() if not line.startswith("# frame")]
    assert replies == [f"PONG {BRIDGE_NAME} {PROTOCOL_VERSION}", "OK 86", "OK 8E", "ERR 7F bad-code outside 80..FF",
                       "ERR ? syntax SEND needs two hex digits, got zz", "ERR ? syntax SEND needs two hex digits, got 8",
                       "ERR ? syntax SEND needs two hex digits, got 186",
                       "ERR ? syntax SEND needs two hex digits, got ", "ERR unknown-request FLY"]
    assert protocol_version(replies[0][5:]) == PROTOCOL_VERSION
    for request, reply in zip(requests[3:-1], replies[3:-1], strict=True):
        assert is_send_refusal(reply) and reply.split(" ")[1] == send_echo(request[5:]), request
    assert not is_send_refusal(replies[-1])
    assert run.stdout.count("# frame") == 2  # only the two good codes went out


# Request lines, good and bad, of every kind the bridge reads, as the bytes before their '\n'. Good SENDs are those the
# emulator acknowledges whatever the simulation's state (STOP, no-op, wake-up, a walk held and stopped): the codes it
# has no primitive for, a second movement during a hold and a robot asleep are its own refusals, and PERCEIVE and
# RESET its own requests, none of which the sketch can have.
_DIFF_REQUESTS = [
    # PING, and what is not quite PING
    b"PING", b"PING\r", b"PI\rNG", b"ping", b"Ping", b"PING ", b" PING", b"\tPING", b"PING x", b"PING\x00 x",
    # SEND that transmits
    b"SEND 8E", b"SEND 8e\r", b"SEND ef", b"SEND B1", b"SEND 86", b"SEND 86\r\r", b"SEND 8E", b"SEND 8E\x00 x",
    # SEND that does not
    b"send 8E", b"Send 8E", b"SEND  8E", b"SEND\t8E", b"SEND 8E ", b"SEND 8E\t", b" SEND 8E", b"SEND 8E 86",
    b"SEND 8E86", b"SEND", b"SEND ", b"SEND 8", b"SEND 186", b"SEND zz", b"SEND 8g", b"SEND 0x86", b"SEND +8",
    b"SEND 7F", b"SEND 7f", b"SEND 00", b"SEND \xe98",
    # empty, blank and unknown lines (the emulator's own requests in lower case are unknown to both)
    b"", b"\r", b" ", b"\t", b"FLY", b"fly high", b"OK 8E", b"PONG", b"perceive", b"reset training 0", b"FL\x00Y",
    b"FLY\xe9",
    # long lines: 32 characters are read, a 33rd makes the line too long ('\r' is not counted); the next line is read
    b"SEND " + b"8" * 27, b"X" * 32, b"X" * 32 + b"\r", b"X" * 33, b"SEND 8E" + b" " * 26, b"P" * 100, b"SEND 8E",
]


def _emulator_answers(data: bytes) -> list[bytes]:
    """What the emulator's line server writes for `data` read one byte at a time, split as _FEED_MAIN splits the
    sketch's; each frame it transmits is written as the sketch's stand-in does, and its PONG names the bridge (the
    identity is the one reply meant to differ)."""
    out = bytearray()
    emulator = Emulator(Steps(), speedup=1.0, clock=FakeClock(), sleep=lambda dt: None)
    emulator._transmit = lambda code: out.extend(b"# frame %02X\r\n" % code)
    rest, last = iter(data), b""

    def read() -> bytes:
        nonlocal last
        if last == b"\n":  # the line before has been answered
            out.extend(_NEXT)
        byte = next(rest, None)
        last = b"" if byte is None else bytes([byte])
        return last

    _LineServer(emulator)._serve_stream(read, out.extend)
    emulated, bridge = (f"PONG {name} {PROTOCOL_VERSION}".encode() for name in (EMULATOR_NAME, BRIDGE_NAME))
    return bytes(out).replace(emulated + b" speedup=1\r\n", bridge + b"\r\n").split(_NEXT)


# The failsafe, on a clock the test sets: each input line is "<ms> <request>" (a request line read at that time) or
# "<ms>" (the loop's failsafe check at that time); the frames and the failsafe's log come out in order.
_FAILSAFE_MAIN = r"""
int main() {
  char line[256];
  LineReader reader;
  while (std::fgets(line, sizeof line, stdin)) {
    char *rest = nullptr;
    fakeMs = std::strtoul(line, &rest, 10);
    Print out;
    if (*rest == ' ') {
      Stream in;
      in.data = rest + 1;  // the request and its '\n'
      in.len = std::strlen(in.data);
      feed(reader, in, out);
    } else {
      failsafe(false, out);
    }
    std::fputs(out.text.c_str(), stdout);
    std::fflush(stdout);
  }
}
"""


def test_the_bridge_s_failsafe_codes_are_the_host_s_held_primitives():
    sketch = SKETCH.read_text()
    [walks] = re.findall(r"^#define WALK_CODES \{([^}]*)\}$", sketch, re.M)
    assert sorted(int(c, 16) for c in walks.split(",")) == sorted(ir.COMMANDS[a] for a in ACTIONS)
    assert f"#define STOP_CODE 0x{ir.COMMANDS[ir.STOP]:02X}\n" in sketch
    [ms] = re.findall(r"^#define FAILSAFE_MS ([0-9]+)UL", sketch, re.M)
    assert int(ms) / 1000 == transmitters.BRIDGE_FAILSAFE_S == SerialTransmitter.failsafe_s > HOLD_S
    # the host times its holds within it: a longer one must be re-sent inside it
    with pytest.raises(ValueError, match="a 6 s hold is cut short by the bridge's failsafe"):
        ActionExecutor(SerialTransmitter.__new__(SerialTransmitter), hold_s=6.0, watchdog_s=None, handle_signals=False)
    ActionExecutor(SerialTransmitter.__new__(SerialTransmitter), hold_s=6.0, repeat_every_s=1.0, watchdog_s=None,
                   handle_signals=False).close()


@needs_gxx
def test_the_bridge_stops_a_walk_the_host_fell_silent_after(tmp_path):
    bridge = _compile_sketch(tmp_path, _FAILSAFE_MAIN, upto="void setup()")
    lines = ["0 SEND 86", "3200 SEND 8E", "9000",  # a hold the host ended itself: nothing more
             "10000 SEND 88", "14999", "15000", "16000",  # the host went silent mid-turn: one STOP at 5 s
             "20000 SEND 87", "24000 PING", "28999", "29000",  # any request shows the host alive
             "30000 SEND A6", "40000",  # a single step ends by itself
             ]
    run = subprocess.run([str(bridge)], input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=10,
                         check=True)
    events = [line for line in run.stdout.splitlines() if line.startswith("#")]
    assert events == ["# frame 86", "# frame 8E", "# frame 88", "# frame 8E", "# failsafe: STOP sent",
                      "# frame 87", "# frame 8E", "# failsafe: STOP sent", "# frame A6"], run.stdout


@needs_gxx
def test_emulator_answers_every_line_as_the_bridge_sketch(tmp_path):
    # The emulator stands in for the board, so each line gets the sketch's answer byte for byte ("\r\n" included) and
    # the same frames: the sketch's line reader and handler, compiled, against the emulator's line server.
    bridge = _compile_sketch(tmp_path, _FEED_MAIN, upto="// STOP for a walk or turn")
    data = b"".join(line + b"\n" for line in _DIFF_REQUESTS) + b"PING"  # a line never ended is never answered
    sketch = subprocess.run([str(bridge)], input=data, capture_output=True, timeout=10, check=True).stdout.split(_NEXT)
    emulated = _emulator_answers(data)
    assert len(sketch) == len(emulated) == len(_DIFF_REQUESTS) + 1 and sketch[-1] == b""
    differ = [(line, want, got) for line, want, got in zip([*_DIFF_REQUESTS, b"PING"], sketch, emulated, strict=True)
              if want != got]
    assert not differ, "\n".join(f"{line!r}: sketch {want!r}, emulator {got!r}" for line, want, got in differ)
    assert sum(answer.count(b"# frame") for answer in sketch) == 9  # the nine good SENDs only


@pytest.mark.parametrize("hang_up", [True, False])
def test_socket_url_at_a_web_server_is_one_line_naming_the_wrong_port(caplog, hang_up):
    # socket://127.0.0.1:8090 (the emulator's camera port) instead of the bridge's: an HTTP server answers PING with a
    # 400 page and hangs up; a chatty device keeps talking. Neither is thirteen "stale reply" warnings.
    import socket
    import threading

    server = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            conn.recv(64)
            conn.sendall(b"<!DOCTYPE HTML>\n<html>\n<p>Error code: 400</p>\n</html>\n")
            if not hang_up:
                time.sleep(1.0)

    threading.Thread(target=serve, daemon=True).start()
    port = server.getsockname()[1]
    try:
        with pytest.raises(DeviceLostError) as e:
            transmitters.open_transmitter(f"socket://127.0.0.1:{port}?boot_wait=0.5&retries=1")
    finally:
        server.close()
    assert str(e.value) == (f"socket://127.0.0.1:{port}?boot_wait=0.5&retries=1: not a RoboSapien bridge (the wrong "
                            "port or baud rate?): it answered PING with '<!DOCTYPE HTML>' and 3 more line(s)")
    assert not [r for r in caplog.records if "stale reply" in r.getMessage()]


@pytest.mark.parametrize("bare, meant", [("/dev/ttyUSB0", "serial:///dev/ttyUSB0"), ("COM3", "serial://COM3"),
                                         ("/dev/lirc0", "lirc-dev:///dev/lirc0"),
                                         ("192.168.4.1:7777", "socket://192.168.4.1:7777")])
def test_a_device_without_its_scheme_gets_the_url_it_meant(bare, meant):
    with pytest.raises(ConfigError, match=f"did you mean {re.escape(meant)}") as e:
        transmitters.parse_url(bare)
    assert exit_status(e.value) == 2


def test_dry_with_a_link_parameter_says_it_takes_only_repeat():
    with pytest.raises(ConfigError, match="unknown parameter 'x'; expected one of repeat"):
        transmitters.parse_url("dry:?x=1")


@pytest.mark.parametrize("url", ["dry:?repeat=0.5", "serial:///dev/null?repeat=0.5", "lirc-dev:///dev/null?repeat=0.5",
                                 "lirc:///nowhere?repeat=0.5", "socket://127.0.0.1:1?repeat=0.5"])
def test_every_link_takes_the_hold_s_repeat_and_the_executor_follows_it(url):
    """A lossy IR path, from any command line that takes --robot URL: `repeat=S` re-sends the held command."""
    assert transmitters.parse_url(url)[2]["repeat"] == 0.5
    with pytest.raises(ConfigError, match="parameter 'repeat'"):
        transmitters.parse_url(url.replace("0.5", "-1"))


def test_a_url_s_repeat_re_sends_the_held_command_as_the_executor_s_own_does():
    sent = {}
    for name, url, kw in (("url", "dry:?repeat=0.5", {}), ("keyword", "dry:", {"repeat_every_s": 0.5}),
                          ("once", "dry:", {})):
        clock = SleepingClock()
        tx = open_transmitter(url, clock=clock)
        ex = ActionExecutor(tx, hold_s=1.6, pause_s=0.0, clock=clock, sleep=clock.sleep, watchdog_s=None,
                            keepalive_s=None, handle_signals=False, **kw)
        ex.execute(0)
        ex.close()
        sent[name] = [c for c in tx.sent if c != "stop"]
    assert sent["url"] == sent["keyword"] == ["walk_forward"] * 4 and sent["once"] == ["walk_forward"]


# Arduino's pin and timing calls, and IRremote's sendRaw, as far as the sketch's sendFrame uses them. The clock is
# virtual (delayMicroseconds advances it), so the waveform is exact. The robot's receiver line idles high through its
# own pull-up: it is low only while the pin is an output driving its latch low, and a pin that drives it high fights
# the receiver. The latch starts low and Arduino's pinMode(INPUT) clears it (AVR's pull-up off), as on the boards.
_FRAME_STUB = r"""
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <vector>
enum { LOW = 0, HIGH = 1, INPUT = 0, OUTPUT = 1 };
static unsigned long now_us = 0;
static int pin_mode = INPUT, latch = LOW, fights = 0, wrong_pin = 0;
static std::vector<unsigned long> edges;  // the times the line changes level, starting high
static int level() { return pin_mode == OUTPUT ? latch : HIGH; }
static int last = HIGH;
static void track() {
  if (pin_mode == OUTPUT && latch == HIGH) ++fights;
  if (level() != last) { edges.push_back(now_us); last = level(); }
}
void pinMode(uint8_t pin, uint8_t mode) {
  wrong_pin |= pin != LINE_PIN;
  pin_mode = mode;
  if (mode == INPUT) latch = LOW;
  track();
}
void digitalWrite(uint8_t pin, uint8_t value) { wrong_pin |= pin != LINE_PIN; latch = value; track(); }
void delayMicroseconds(unsigned int us) { now_us += us; }
void noInterrupts() {}
void interrupts() {}
struct IrSenderStub {
  void sendRaw(const uint16_t *buf, uint8_t len, uint8_t khz) {
    std::printf("%u", khz);
    for (uint8_t i = 0; i < len; ++i) std::printf(" %u", buf[i]);
    std::printf("\n");
  }
};
[[maybe_unused]] static IrSenderStub IrSender;
"""
_FRAME_MAIN = r"""
int main() {
  for (int code = 0x80; code <= 0xFF; ++code) {
    edges.clear();
    now_us = 0;
    sendFrame(static_cast<uint8_t>(code));
#if DRIVE_RECEIVER_LINE
    std::printf("%d %d %d", last, fights, wrong_pin);  // the line's level after the frame, then the faults
    for (std::size_t i = 1; i < edges.size(); ++i) std::printf(" %lu", edges[i] - edges[i - 1]);
    std::printf("\n");
#endif
  }
}
"""


def _compile_frame(tmp_path: Path, drive_receiver_line: int) -> Path:
    """The sketch's pins, timing defines, frame buffer and sendFrame, compiled for this machine against stand-ins for
    Arduino's pins and IRremote's sender, in the drive mode `drive_receiver_line`; returns the executable."""
    sketch = SKETCH.read_text()
    [pins] = re.findall(r"^#if defined\(ARDUINO_ARCH_AVR\)$.*?^#endif$", sketch, re.M | re.S)
    defines = [f"#define DRIVE_RECEIVER_LINE {drive_receiver_line}"]
    defines += re.findall(r"^#define (?:UNIT_US|CARRIER_KHZ) .*$", sketch, re.M)
    code = "static uint16_t frame[17];" + sketch.split("static uint16_t frame[17];", 1)[1].split("static int hexDigit")[0]
    return _gxx(tmp_path / f"frame{drive_receiver_line}", [pins, *defines, _FRAME_STUB, code, _FRAME_MAIN])


def _frame_ok(timings: list[int], code: int) -> None:
    # The host's decoder reads the frame as `code`, and each duration is within 0.1 % of the host's encoder (the
    # sketch rounds the unit to 833 us; a receiver allows +-20 %).
    assert ir.decode(timings) == code
    want = ir.encode(code)
    assert len(timings) == len(want) and all(abs(got - w) <= 1e-3 * w for got, w in zip(timings, want, strict=True))


@needs_gxx
def test_bridge_sketch_transmits_every_code_as_the_host_encodes_it(tmp_path):
    # The sketch's frame builder and transmitter, compiled: through IRremote (marks and spaces at 39 kHz) and as the
    # waveform it drives onto the robot's receiver line, for every code 80..FF.
    raw = subprocess.run([str(_compile_frame(tmp_path, 0))], capture_output=True, text=True, timeout=10, check=True)
    rows = [list(map(int, line.split())) for line in raw.stdout.splitlines()]
    assert len(rows) == 128
    for code, (khz, *timings) in zip(range(0x80, 0x100), rows, strict=True):
        assert khz == 39
        _frame_ok(timings, code)
    wire = subprocess.run([str(_compile_frame(tmp_path, 1))], capture_output=True, text=True, timeout=10, check=True)
    rows = [list(map(int, line.split())) for line in wire.stdout.splitlines()]
    assert len(rows) == 128
    for code, (level_after, fights, wrong_pin, *timings) in zip(range(0x80, 0x100), rows, strict=True):
        # Released (idle high) after the frame, never driven high, only LINE_PIN touched; the edges after the first
        # fall are the frame's marks (low) and spaces (high), mark first.
        assert (level_after, fights, wrong_pin) == (1, 0, 0), hex(code)
        _frame_ok(timings, code)


class _Standing(Steps):
    """Steps whose robot stands where the scoring test puts it: enough for a robot environment's measurements."""

    def measurement(self):
        from tasks.hardware.perception import Measurement

        return Measurement(robot_pose=(-0.6, 0.0, 0.0), ball_xy=(0.0, 0.0), fallen=False, outcome="none")


def test_a_url_s_repeat_reaches_the_executor_of_a_robot_env():
    """make_robot_env shares one link per URL: the URL's repeat= must come through the shared handle too."""
    emulator = Emulator(_Standing(), speedup=10.0)
    with TcpServer(emulator) as server:
        env = make_robot_env(f"{server.url}?repeat=0.8", watchdog_s=None, keepalive_s=None)
        try:
            assert env.executor.repeat_every_s == 0.8
            env.reset()
            emulator.received.clear()
            env.step(0)
        finally:
            env.close()
    sends = [line for line in emulator.received if line.startswith("SEND")]
    assert sends[:4] == ["SEND 86"] * 4 and sends[4] == "SEND 8E"  # 3.2 s held, re-sent every 0.8 s


def test_the_guide_s_one_action_check_of_a_wifi_bridge_walks_once():
    """Over socket:// the bridge stops the robot when `send` hangs up: the guide's step 4 holds a whole action over
    one connection instead. Its command, run against the emulator on a TCP port, is one walk_forward."""
    import sys

    guide = (Path(transmitters.__file__).parent / "README.md").read_text()
    command = re.search(r'`python -c "(from tasks\.hardware import\s+ActionExecutor.*?)"`', guide, re.S).group(1)
    emulator = Emulator(Steps(), speedup=1.0)
    with TcpServer(emulator) as server:
        code = re.sub(r"\s+", " ", command).replace("socket://ADDRESS:7777", server.url)
        subprocess.run([sys.executable, "-c", code], check=True, timeout=60, cwd=Path(transmitters.__file__).parents[2])
    assert emulator.backend.actions == [0] and emulator.rejected_holds == 0
