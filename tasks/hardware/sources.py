"""Perception sources by name, and the two wrappers that put them together for the robot environment.

    camera:DEVICE?calib=FILE      the head camera (tasks.perception.real.CameraSource): egocentric ball and posts
    overhead:SOURCE?calib=FILE    the overhead tracker (tasks.hardware.tracker): pose, ball, falls, goals and outs

`ResetBy` lets one party set up each episode (the emulator's RESET, or the operator told where to put the ball) while
the cameras measure, so nobody types during an episode. `Merged` combines several sources' measurements piece by piece
(the first source that measured a piece wins; a fall or an event from any source counts) until a filter fusing them
takes its place. `SharedSource` opens each spec once in a process, for all the environments that measure with it.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import threading
from typing import Any, TextIO
from urllib.parse import parse_qsl

from tasks.field import FieldParams
from tasks.hardware.errors import ConfigError, OperatorQuit, missing_package
from tasks.hardware.perception import EVENTS, Measurement, PerceptionSource, placement, placement_targets

PREFIXES = ("camera:", "overhead:")
# The measured pieces Merged takes from the first source that has them: every field but the events.
_PIECES = tuple(f.name for f in dataclasses.fields(Measurement) if f.name not in ("fallen", "outcome"))


def check_spec(spec: str, option: str) -> None:
    """Validate a source spec without opening anything (a clear error before any device is touched)."""
    if not isinstance(spec, str) or not spec.startswith(PREFIXES):
        raise ConfigError(f"{option}: expected one of {', '.join(p + '...' for p in PREFIXES)}, got {spec!r}")
    if spec.startswith("overhead:"):
        try:
            from tasks.hardware.tracker import parse_tracker_spec
        except ImportError as e:  # the tracker is OpenCV's
            raise missing_package(f"{option} overhead:", e) from None

        parse_tracker_spec(spec)
    else:
        _camera_spec(spec)
        try:  # the head camera and its world model (the tasks.perception package) are OpenCV's
            import tasks.perception.real  # noqa: F401
        except ImportError as e:
            raise missing_package(f"{option} camera:", e) from None


def _camera_spec(spec: str) -> tuple[str, str]:
    device, _, query = spec[len("camera:"):].rpartition("?")
    pairs = parse_qsl(query, keep_blank_values=True)
    unknown = [key for key, _ in pairs if key != "calib"]
    if device and unknown:  # a typo, refused by name as the tracker's are (it had become part of the file's name)
        raise ConfigError(f"--perception {spec!r}: unknown parameter {unknown[0]!r}; the head camera takes calib=FILE "
                          "only")
    if len(pairs) > 1:
        raise ConfigError(f"--perception {spec!r}: parameter 'calib' given twice")
    calib = pairs[0][1] if pairs else ""
    if not device or not calib:
        raise ConfigError(f"--perception {spec!r}: expected camera:DEVICE?calib=FILE (a camera calibration from "
                          "python -m tasks.perception.real calibrate)")
    return device, calib


def open_source(spec: str, *, field: FieldParams | None = None) -> PerceptionSource:
    """Open the source a spec names (see the module doc)."""
    check_spec(spec, "perception source")
    if spec.startswith("overhead:"):
        from tasks.hardware.tracker import open_tracker

        return open_tracker(spec, field=field)
    device, calib = _camera_spec(spec)
    try:
        from tasks.perception.real import CameraSource
    except ImportError as e:
        raise missing_package("--perception camera:", e) from None
    from tasks.perception.camera import CameraConfigError

    try:
        return CameraSource(device, calib, field=field)
    except CameraConfigError as e:
        raise ConfigError(str(e)) from None


class SharedSource:
    """One opened source per spec (and field) in a process, shared by reference count and closed with its last user.

    The learner measures its training and its scoring environment with the same camera, and a webcam refuses a second
    streaming handle. The two take turns episode by episode, so the source's per-episode state (its `reset`) is never
    in use by both at once.
    """

    _open: dict[tuple[str, FieldParams | None], list[Any]] = {}  # (spec, field) -> [source, users]
    _lock = threading.Lock()

    def __init__(self, key: tuple[str, FieldParams | None], inner: PerceptionSource) -> None:
        self._key, self._inner, self._closed = key, inner, False

    @classmethod
    def open(cls, spec: str, *, field: FieldParams | None = None) -> SharedSource:
        key = (spec, field)
        with cls._lock:  # held while opening: a second user waits for the first's source rather than opening another
            entry = cls._open.get(key)
            if entry is None:
                entry = cls._open[key] = [open_source(spec, field=field), 0]
            entry[1] += 1
            return cls(key, entry[0])

    def __getattr__(self, name: str) -> Any:  # reset, measure, set_prior, live_view ...: the source's own
        return getattr(self._inner, name)

    def close(self) -> None:
        with self._lock:  # closed under the lock too: a camera is released before anyone opens it again
            if self._closed:
                return
            self._closed = True
            entry = self._open[self._key]
            entry[1] -= 1
            if entry[1] == 0:
                del self._open[self._key]
                self._inner.close()


def _set_prior(source: Any, pose: Any) -> None:
    """Hand a source the predicted pose, where it labels what it sees with one (`CameraSource.set_prior`)."""
    set_prior = getattr(source, "set_prior", None)
    if set_prior is not None:
        set_prior(pose)


class Merged:
    """Several sources as one (see the module doc)."""

    def __init__(self, sources: list[PerceptionSource]) -> None:
        if not sources:
            raise ValueError("Merged: no sources")
        self.sources = list(sources)

    def reset(self, task: str, episode: int) -> None:
        for s in self.sources:
            s.reset(task, episode)

    def set_prior(self, pose: Any) -> None:
        for s in self.sources:
            _set_prior(s, pose)

    def measure(self) -> Measurement:
        parts = [s.measure() for s in self.sources]
        kw: dict[str, Any] = {}
        for name in _PIECES:
            kw[name] = next((getattr(m, name) for m in parts if getattr(m, name) is not None), None)
        falls = [m.fallen for m in parts if m.fallen is not None]
        kw["fallen"] = any(falls) if falls else None
        outcomes = [m.outcome for m in parts if m.outcome is not None]
        kw["outcome"] = next((o for o in outcomes if o in EVENTS), "none" if outcomes else None)
        return Measurement(**kw)

    def close(self) -> None:
        for s in self.sources:
            s.close()


class ResetBy:
    """`resetter` sets up each episode, `source` measures."""

    def __init__(self, resetter: Any, source: PerceptionSource) -> None:
        self.resetter, self.source = resetter, source

    def reset(self, task: str, episode: int) -> None:
        self.resetter.reset(task, episode)
        self.source.reset(task, episode)

    def set_prior(self, pose: Any) -> None:
        _set_prior(self.source, pose)

    def measure(self) -> Measurement:
        return self.source.measure()

    def close(self) -> None:
        try:
            self.source.close()
        finally:
            close = getattr(self.resetter, "close", None)
            if close is not None:
                close()


class ResetPrompt:
    """The operator's only job with cameras: put robot and ball where the next episode starts, then press Enter."""

    def __init__(self, input: TextIO | None = None, output: TextIO | None = None,
                 field: FieldParams | None = None, live_view: Any = None, view_path: str | None = None) -> None:
        self._in = input if input is not None else sys.stdin
        self._out = output if output is not None else sys.stderr
        self.field = field or FieldParams()
        # An overhead tracker's `live_view(targets, path)`: the camera's frame with where robot and ball go drawn in.
        self.live_view = live_view
        self.view_path = view_path or os.path.join(tempfile.gettempdir(), "robosapien-reset.png")

    def targets(self, task: str, episode: int) -> dict[str, tuple[float, float]]:
        """Where the ball and the robot go (field m); nothing fixed for a training situation."""
        return placement_targets(task, episode, self.field)

    def where(self, task: str, episode: int) -> str:
        return placement(task, episode, self.field)

    def reset(self, task: str, episode: int) -> None:
        if self.live_view is not None:
            shown = self.live_view(self.targets(task, episode), self.view_path)
            self._out.write(f"(live view: {shown})\n")
        self._out.write(self.where(task, episode) + ", then press Enter (q quits): ")
        self._out.flush()
        from tasks.hardware.teleop import active_reader  # a keyboard teacher on this stream owns its reading

        teacher = active_reader(self._in)  # through it, Enter and q are text here, and space is no emergency stop
        line = teacher.read_line(self._out) if teacher is not None else self._in.readline()
        if not line or line.strip().lower() == "q":
            raise OperatorQuit("operator: quit at the reset prompt")

    def close(self) -> None:
        pass
