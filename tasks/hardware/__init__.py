"""The hardware adapter: run, teach and learn on a real RoboSapien over infrared, or on the emulator.

    env = make_robot_env("serial:///dev/ttyUSB0")        # IR bridge; the operator console is the perception
    env = make_robot_env("socket://192.168.4.1:7777", tracker="overhead:0?calib=field.json")  # Wi-Fi bridge, camera
    env = make_robot_env("lirc-dev:///dev/lirc0")        # a Raspberry Pi's gpio-ir-tx, no daemon
    env = make_robot_env("lirc:///var/run/lirc/lircd")   # lircd with lircd/robosapien.lircd.conf installed
    env = make_robot_env("serial:///dev/pts/7", speedup=20)  # the emulator (`python -m tasks.hardware.cli emulator`)

See tasks/hardware/README.md: the build guide and wiring, LIRC, the bridge's line protocol, the overhead tracker, the
emulator, calibration and safety.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from tasks.hardware.errors import (
    CommandRefusedError,
    ConfigError,
    DeviceLostError,
    EmergencyStop,
    HardwareError,
    OperatorAbort,
    OperatorQuit,
    PerceptionError,
    TransmitterError,
    TransmitTimeoutError,
    UnknownCommandError,
    WatchdogStop,
    exit_status,
)
from tasks.hardware.executor import ACTIONS, ActionExecutor, emergency_stop_all
from tasks.hardware.ir import COMMANDS, STOP
from tasks.hardware.perception import EmulatorPerception, Measurement, OperatorConsole, PerceptionSource
from tasks.hardware.transmitters import LINK_KW, Transmitter, open_transmitter

_EXECUTOR_KW = ("hold_s", "pause_s", "repeat_every_s", "watchdog_s", "keepalive_s", "clock", "sleep", "handle_signals")
_ENV_KW = ("field", "time_limit_s", "max_age_s", "fallback")


def make_robot_env(url: str, *, task: str = "scoring_test", perception: PerceptionSource | str | None = None,
                   tracker: PerceptionSource | str | None = None, speedup: float | None = None,
                   world_model: Any = None, odometry: Any = None, **kw: Any):
    """Open the robot at `url` (serial://, socket://, lirc-dev://, lirc://, dry:) as a `dm_env.Environment`.

    Errors are `tasks.hardware.errors` exceptions with one-line messages: `ConfigError` for bad input (a URL, an
    option; `exit_status(e)` is 2), other `HardwareError`s for faults (a missing device; 3), with STOP sent wherever
    a transmitter was open.

    `perception` (a source, or "camera:DEVICE?calib=FILE") and `tracker` (a source, or "overhead:SOURCE?calib=FILE")
    measure during episodes; with either, nobody types: the emulator (RESET) or the operator, told where to put the
    ball (`sources.ResetPrompt`), only sets up each episode, and lost perception is an error. With neither, perception
    is the emulator's served one on the emulator, and the operator console (also the fallback) otherwise. A source
    object given as `perception` alone is used as it is. `speedup` divides the action timing: 1.0 by default, and on
    the emulator the emulator's own (it says so in its PONG).
    `world_model`: a `tasks.perception.world_model.WorldModel` that fuses the measurements with the executed actions'
    odometry (posts, field lines, centre circle; see `RobotEnv`); by default a new one where `perception` is the head
    camera's spec ("camera:..."), which sees the pose only through them; False (or None elsewhere) holds the last
    measurement instead.
    `odometry`: the robot's primitive calibration (a `calibrate --out` file, or its table from
    `tasks.hardware.calibrate.load_odometry`), the motion model of the world model made by default; without it the
    model's own table, which leaves a robot that walks or turns other than the model believed off by the difference.
    Other keywords: executor `hold_s, pause_s, repeat_every_s, watchdog_s, keepalive_s, clock, sleep, handle_signals`;
    environment `field, time_limit_s, max_age_s, fallback`; transmitter `timeout, retries, retry_delay, boot_wait`
    (`transmitters.LINK_KW`; a backend without a use for one, such as a dry run or lircd's boot wait, drops it).
    """
    from tasks import TASK_NAMES
    from tasks.hardware.robot_env import RobotEnv

    unknown = sorted(set(kw) - set(_EXECUTOR_KW) - set(_ENV_KW) - set(LINK_KW))
    if unknown:
        raise TypeError(f"make_robot_env: unknown keyword(s) {unknown}; expected some of "
                        f"{sorted(_EXECUTOR_KW + _ENV_KW + LINK_KW)}")
    if task not in TASK_NAMES:
        raise ConfigError(f"task: expected one of {list(TASK_NAMES)}, got {task!r}")
    if speedup is not None and not (isinstance(speedup, int | float) and speedup > 0):
        raise ConfigError(f"speedup: expected a positive number, got {speedup!r}")
    from tasks.hardware import sources

    for spec, option in ((perception, "--perception"), (tracker, "--tracker")):
        if isinstance(spec, str):
            sources.check_spec(spec, option)  # bad input is reported before any device is opened
    table = _odometry(odometry)
    made = world_model is None and makes_world_model(perception)
    if table is not None and not made:  # before the link opens: bad input moves nothing
        raise ConfigError("odometry: it is the motion model of the world model that make_robot_env makes for a head "
                          "camera (perception='camera:...'); give your own WorldModel its odometry instead")
    transmitter = _SharedLink.open(url, **{k: kw[k] for k in LINK_KW if k in kw})
    executor = None
    opened: list[Any] = []
    try:
        if speedup is None:
            speedup = _advertised_speedup(getattr(transmitter, "identity", ""))
        env_kw = {k: kw[k] for k in _ENV_KW if k in kw}
        field = env_kw.get("field")
        wm = None if world_model is False else world_model
        if made:
            from tasks.perception.world_model import WorldModel  # numpy only

            wm = WorldModel(field, odometry=table)
        # A source object alone keeps its own resets (tests, custom set-ups); named sources and the tracker do not.
        for spec in (tracker, perception if isinstance(perception, str) or tracker is not None else None):
            if spec is not None:
                opened.append(sources.SharedSource.open(spec, field=field) if isinstance(spec, str) else spec)
        if opened:
            measured = opened[0] if len(opened) == 1 else sources.Merged(opened)
            emulated = getattr(transmitter, "is_emulator", False)
            view = next((getattr(s, "live_view", None) for s in opened if hasattr(s, "live_view")), None)
            resetter = (EmulatorPerception(transmitter) if emulated
                        else sources.ResetPrompt(field=field, live_view=view))
            perception = sources.ResetBy(resetter, measured)
        elif perception is None:
            if getattr(transmitter, "is_emulator", False):
                perception = EmulatorPerception(transmitter)
            else:
                perception = OperatorConsole(field=field)
                env_kw.setdefault("fallback", perception)
        executor = ActionExecutor(transmitter, speedup=speedup, **{k: kw[k] for k in _EXECUTOR_KW if k in kw})
        executor.wake()  # it may have fallen asleep before the link opened
        return RobotEnv(executor, perception, task=task, world_model=wm, **env_kw)
    except BaseException:
        for source in opened:
            try:
                source.close()
            except Exception:  # noqa: BLE001 - the error that brought us here is the one to report
                pass
        if executor is not None:
            executor.close()  # sends STOP
        else:
            try:
                transmitter.send(STOP)
            except Exception:  # noqa: BLE001 - the error that brought us here is the one to report
                pass
        transmitter.close()
        raise


def makes_world_model(perception: Any) -> bool:
    """Whether `make_robot_env` makes a world model (when given none) for this `perception`: the head camera's spec,
    which sees the pose only through posts and lines."""
    return isinstance(perception, str) and perception.startswith("camera:")


def _odometry(odometry: Any) -> Any:
    """`make_robot_env`'s odometry as a checked table (None: the model's own); bad input is a ConfigError."""
    if odometry is None or isinstance(odometry, dict):
        table = odometry
    else:
        from tasks.hardware.calibrate import load_odometry  # CalibrationError is a ConfigError: one line

        table = load_odometry(odometry)
    if table is not None:
        from tasks.perception.world_model import checked_odometry

        try:
            checked_odometry(table)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    return table


_MOVES = frozenset(COMMANDS[name] for name in ACTIONS)


class _SharedLink(Transmitter):
    """One open transmitter per URL in a process, shared by reference count.

    The learner opens a training and a scoring environment on the same robot; two serial ports open on one device
    would steal each other's replies. Sends are serialised by the transmitter's own lock.
    """

    _open: dict[str, list[Any]] = {}  # url -> [transmitter, users]
    _last: dict[str, tuple[float, int]] = {}  # url -> (time.monotonic(), code) of the last frame any user sent
    _lock = threading.Lock()

    def __init__(self, url: str, inner: Transmitter) -> None:
        self.url, self._inner, self._closed = url, inner, False
        # the link's settings that the base class declares, so that `__getattr__` (missing names only) never sees them
        self.repeat_every_s = inner.repeat_every_s

    @classmethod
    def open(cls, url: str, **kw: Any) -> _SharedLink:
        with cls._lock:
            entry = cls._open.get(url)
            if entry is None or getattr(entry[0], "closed", False):
                entry = cls._open[url] = [open_transmitter(url, **kw), 0]
            entry[1] += 1
            return cls(url, entry[0])

    def _send(self, code: int) -> None:
        if self._closed:
            raise DeviceLostError(f"{self.url}: this handle is closed")
        self._inner.send(code)
        _SharedLink._last[self.url] = (time.monotonic(), code)

    @property
    def last_frame_at(self) -> float | None:
        """When any user of this link last sent a frame (`time.monotonic()`): an idle user's keep-alive waits for it."""
        last = _SharedLink._last.get(self.url)
        return None if last is None else last[0]

    @property
    def link_moving(self) -> bool:
        """Whether the link's last frame, from any user, started a macro action that no STOP has ended yet."""
        last = _SharedLink._last.get(self.url)
        return last is not None and last[1] in _MOVES

    def __getattr__(self, name: str) -> Any:  # identity, is_emulator, request, sent ...
        return getattr(self._inner, name)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            entry = self._open.get(self.url)
            if entry is not None and entry[0] is self._inner:
                entry[1] -= 1
                if entry[1] > 0:
                    return
                del self._open[self.url]
                _SharedLink._last.pop(self.url, None)  # a link opened later starts with no frame of this one's
        self._inner.close()


def _advertised_speedup(identity: str) -> float:
    for word in identity.split():
        if word.startswith("speedup="):
            try:
                return float(word[len("speedup="):])
            except ValueError:
                break
    return 1.0


__all__ = [
    "ACTIONS", "ActionExecutor", "CommandRefusedError", "ConfigError", "DeviceLostError", "EmergencyStop", "EmulatorPerception",
    "HardwareError", "Measurement", "OperatorAbort", "OperatorConsole", "OperatorQuit", "PerceptionError",
    "PerceptionSource", "TransmitTimeoutError", "TransmitterError", "UnknownCommandError", "WatchdogStop", "emergency_stop_all",
    "exit_status", "make_robot_env", "open_transmitter",
]
