"""The overhead tracker: a camera above the field measures the robot's pose, the ball, falls, goals and outs.

    python -m tasks.hardware calibrate-field --camera SOURCE --out field.json [--corners "u,v u,v u,v u,v"]
    tracker = open_tracker("overhead:SOURCE?calib=field.json")      # a PerceptionSource for the robot environment
    env = make_robot_env("serial:///dev/ttyUSB0", tracker="overhead:0?calib=field.json")

SOURCE is anything `cv2.VideoCapture` opens: a camera index (`0`), a device (`/dev/video2`), a video file, or an
MJPEG stream (`http://HOST:PORT/overhead.mjpg`, e.g. the emulator's).

Per measurement (the robot stands still: every action ends with STOP), the tracker drops buffered frames of a live
source, then looks at `frames` frames: the robot's ArUco marker (tasks/hardware/markers.py: id 0, flat on the head,
top edge towards the face) gives the pose through the field homography, with the parallax of the head's height taken
out when the calibration knows where the camera is; the ball is the largest blob of its colour (HSV range, as the
head camera's detector declares it), its centroid mapped the same way.

Falls: the marker is flat on the head, so a standing robot shows it square; a fallen one shows it foreshortened or not
at all. A frame votes "fallen" when the marker's shape on the ground plane is squeezed below cos(`fall_tilt_deg`)
across some axis (`marker_tilt_deg`), or when the marker is lost after it was seen away from the image border;
`fall_frames` votes in a row (across measurements too) make a fall. A marker lost near the border, or never seen in
an episode, is lost perception (`PerceptionError`): the robot walked out of view, or the camera does not see it.

Goals and outs come from the ball through `tasks.rules.ball_event`, the simulation's own rules; with the ball unseen
the outcome is left to the robot environment (which holds the last estimate).

The calibration file (schema `robosapien-field-calibration/1`, written atomically) holds the image size, the
homography from pixels to the field (m), how it was made, its residual, and optionally `camera_xyz`, the camera's
position in the field frame (m) for the parallax correction. A file made for another camera (another image size) is
refused with `ConfigError`.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import parse_qsl

import cv2
import numpy as np

from robosapien_io import atomic
from robosapien_io.checks import finite_float, finite_number
from tasks.field import FieldParams
from tasks.hardware import markers
from tasks.hardware.errors import ConfigError, DeviceLostError, PerceptionError
from tasks.hardware.perception import Measurement
from tasks.hardware.transmitters import seconds
from tasks.perception.detect import ColorRange
from tasks.rules import ball_event

log = logging.getLogger(__name__)

SCHEMA = "robosapien-field-calibration/1"
_CALIB_KEYS = {"schema", "image_size", "homography", "method", "rms_m", "points", "camera", "camera_xyz", "created"}
MARKER_SIZE_M = 0.08  # the head marker's black square, edge to edge: the head's footprint (7 x 8 cm), on a plate
                      # with a white border of one cell (1.3 cm) all round
MARKER_HEIGHT_M = 0.36  # above the floor, on top of a standing RoboSapien's head (about 34 cm tall, plus a mount)
# The marker's centre lies this far ahead of the robot's centre (negative: behind): on a plate reaching back from the
# head, its front edge 2 cm behind the head's centre, so that seen from a camera above the field's centre it does not
# hide a ball at the robot's feet (the parallax shifts the head's image outwards, over the ball when the robot faces
# away from the centre). A larger marker goes as much further back (`marker_offset_for`).
MARKER_CLEARANCE_M = 0.02


def marker_offset_for(marker_size_m: float) -> float:
    """The offset (m) of a marker `marker_size_m` across whose front edge is `MARKER_CLEARANCE_M` behind the head."""
    return -(0.5 * marker_size_m + MARKER_CLEARANCE_M)


MARKER_OFFSET_M = marker_offset_for(MARKER_SIZE_M)  # -0.06
# What a marker's mounting can be: on a plate on the head of a 35 cm robot, not a metre up, and reaching at most a
# robot's length from the head's centre (more is centimetres typed as metres, or a sign that went astray in a typo).
MARKER_HEIGHT_MAX_M = 1.0
MARKER_OFFSET_MAX_M = 0.3
# Where the camera can be: within this of the field's centre on every axis (a room's camera is a few metres from it, the
# emulator's 10 m up; more is centimetres typed as metres), and its lens at least CAMERA_CLEARANCE_M above the head
# marker. A camera that sees the field from above is far higher; at or below the marker the parallax correction
# would mirror the robot's pose through the point below the camera, and just above it would shrink every pose to it.
CAMERA_AT_MAX_M = 30.0
CAMERA_CLEARANCE_M = 0.5
# The ball seen from above: bright orange. Dimmer orange-brown (a goal's frame in shade) is not the ball.
BALL_COLOUR = ColorRange(4, 22, 120, 120)


# -- calibration ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FieldCalibration:
    """Pixels -> field plane (z = 0): `homography` (3 x 3) for frames of `image_size` (w, h)."""

    image_size: tuple[int, int]
    homography: np.ndarray
    method: str = "markers"
    rms_m: float = 0.0
    points: int = 4
    camera: str = ""
    camera_xyz: tuple[float, float, float] | None = None
    created: str = ""
    path: str = ""  # the file it was read from, to name in errors (not written)

    def to_field(self, pixels: np.ndarray, height_m: float = 0.0) -> np.ndarray:
        """Field positions (n x 2, m) of pixels (n x 2) showing points `height_m` above the floor."""
        pts = cv2.perspectiveTransform(np.asarray(pixels, np.float64).reshape(-1, 1, 2), self.homography)[:, 0]
        if height_m and self.camera_xyz is not None:
            # The ray through the pixel meets the floor beyond the point: pull it back towards the camera's nadir.
            cx, cy, cz = self.camera_xyz
            pts = np.array([cx, cy]) + (pts - np.array([cx, cy])) * (cz - height_m) / cz
        return pts

    def to_image(self, field_xy: np.ndarray) -> np.ndarray:
        inv = np.linalg.inv(self.homography)
        return cv2.perspectiveTransform(np.asarray(field_xy, np.float64).reshape(-1, 1, 2), inv)[:, 0]

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"schema": SCHEMA, "image_size": list(self.image_size),
                               "homography": np.asarray(self.homography).tolist(), "method": self.method,
                               "rms_m": self.rms_m, "points": self.points, "camera": self.camera,
                               "created": self.created or _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
        if self.camera_xyz is not None:
            out["camera_xyz"] = list(self.camera_xyz)
        return out


def _fail(path: str | Path, message: str) -> ConfigError:
    return ConfigError(f"field calibration {path}: {message}")


def checked_camera_xyz(values: Any, name: str, *, shown: str | None = None) -> tuple[float, float, float]:
    """The camera's position (m, field frame) as three floats, or ConfigError naming `name` (and `shown`, the value as
    the user gave it): finite numbers (no bools), each within CAMERA_AT_MAX_M of the field's centre, Z above the
    floor."""
    shown = repr(values) if shown is None else shown
    if not (isinstance(values, list | tuple) and len(values) == 3 and all(finite_float(v) for v in values)
            and values[2] > 0):
        raise ConfigError(f"{name}: expected X,Y,Z in metres, three finite numbers with Z > 0, got {shown}")
    if not all(abs(v) <= CAMERA_AT_MAX_M for v in values):
        raise ConfigError(f"{name}: {shown} is more than {CAMERA_AT_MAX_M:g} m from the field's centre; X,Y,Z are "
                          "in metres (centimetres typed?)")
    return float(values[0]), float(values[1]), float(values[2])


def check_camera_clearance(camera_xyz: tuple[float, float, float], marker_height_m: float, name: str) -> None:
    """ConfigError naming `name` unless the camera is CAMERA_CLEARANCE_M or more above the head marker."""
    if not camera_xyz[2] >= marker_height_m + CAMERA_CLEARANCE_M:
        raise ConfigError(f"{name}: the camera at {camera_xyz[2]:g} m is not {CAMERA_CLEARANCE_M:g} m above the head "
                          f"marker at {marker_height_m:g} m (marker_height): Z is the lens's height above the floor, "
                          "in metres, and a camera seeing the field from above is higher")


def load_field_calibration(path: str | Path) -> FieldCalibration:
    """Read and validate a field calibration file; `ConfigError` names the file and the field."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise _fail(path, "no such file (make one with `python -m tasks.hardware calibrate-field`)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise _fail(path, f"not readable JSON ({e})") from None
    if not isinstance(data, dict):
        raise _fail(path, "expected a JSON object")
    if data.get("schema") != SCHEMA:
        if "camera_matrix" in data:  # the two calibrations are easily swapped: both are JSON beside each other
            raise _fail(path, "is a head camera's calibration (python -m tasks.perception.real calibrate, for "
                              "--perception camera:); the overhead tracker needs one from `python -m tasks.hardware "
                              "calibrate-field`")
        raise _fail(path, f"schema: expected {SCHEMA!r}, got {data.get('schema')!r}")
    unknown = sorted(set(data) - _CALIB_KEYS)
    if unknown:
        raise _fail(path, f"unknown field(s) {unknown}; expected some of {sorted(_CALIB_KEYS)}")
    size = data.get("image_size")
    if not (isinstance(size, list) and len(size) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
        raise _fail(path, f"image_size: expected [width, height] in pixels, got {size!r}")
    try:
        hom = np.array(data.get("homography"), dtype=np.float64)
    except (TypeError, ValueError):
        hom = np.zeros(0)
    if hom.shape != (3, 3) or not np.all(np.isfinite(hom)) or abs(np.linalg.det(hom)) < 1e-18:
        raise _fail(path, "homography: expected an invertible 3 x 3 matrix of numbers")
    xyz = data.get("camera_xyz")
    if xyz is not None:
        xyz = checked_camera_xyz(xyz, f"field calibration {path}: camera_xyz")
    rms = data.get("rms_m", 0.0)
    if not (finite_float(rms) and rms >= 0):
        raise _fail(path, f"rms_m: expected a number >= 0, got {rms!r}")
    points = data.get("points", 4)
    if isinstance(points, bool) or not isinstance(points, int) or points < 4:
        raise _fail(path, f"points: expected the whole number of points the homography was fitted to (>= 4), got "
                          f"{points!r}")
    return FieldCalibration(image_size=(size[0], size[1]), homography=hom, method=str(data.get("method", "")),
                            rms_m=float(rms), points=points, camera=str(data.get("camera", "")),
                            camera_xyz=xyz, created=str(data.get("created", "")), path=str(path))


def write_field_calibration(path: str | Path, calib: FieldCalibration) -> Path:
    """Write atomically: a temporary file in the same folder, then a rename (a crash leaves the old file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_json(path, calib.to_json(), sort_keys=False, indent=1)
    return path


def _fit(pixels: np.ndarray, field_xy: np.ndarray, image_size: tuple[int, int], method: str, camera: str,
         camera_xyz: tuple[float, float, float] | None) -> FieldCalibration:
    hom, _ = cv2.findHomography(np.asarray(pixels, np.float64), np.asarray(field_xy, np.float64), 0)
    if hom is None:
        raise ConfigError(f"field calibration: the {len(pixels)} points do not fix a homography (three in a line?)")
    calib = FieldCalibration(image_size=image_size, homography=hom, method=method, points=len(pixels), camera=camera,
                             camera_xyz=camera_xyz)
    rms = float(np.sqrt(np.mean(np.sum((calib.to_field(pixels) - field_xy) ** 2, axis=1))))
    return FieldCalibration(**{**calib.__dict__, "rms_m": rms})


def detect_markers(image: np.ndarray) -> dict[int, np.ndarray]:
    """ArUco markers in a BGR/RGB/grey frame: id -> 4 x 2 corner pixels (OpenCV's order)."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    params = cv2.aruco.DetectorParameters()
    # Corners from lines fitted to the marker's whole edges: the 8 cm head marker is only about 23 pixels across in a
    # 1600 x 1200 view of the field, where corner-point refinement (SUBPIX) read its heading up to 3.9 deg off and the
    # turns 3 % large (benchmarks/bench_hw_calibrate.py; docs/experiments.md, 2026-12-18).
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_CONTOUR
    # Each cell's bit read from 8 x 8 pixels of the rectified marker, not OpenCV's 4 x 4: a marker about 20 pixels
    # across through a soft lens is read in 49-50 of 50 frames so, in 31-38 at 4 x 4 (benchmarks/bench_hw_tracker_sizing.py
    # --blur 1; docs/experiments.md, 2026-12-18). Only the identification changes: the corners are the contour's either way.
    params.perspectiveRemovePixelPerCell = 8
    corners, ids, _ = cv2.aruco.ArucoDetector(markers.dictionary(), params).detectMarkers(grey)
    if ids is None:
        return {}
    return {int(i): c.reshape(4, 2).astype(np.float64) for i, c in zip(ids.ravel(), corners, strict=True)}


_CORNER_ORDER = ", ".join(markers.CORNER_NAMES)


def _way_round(px: np.ndarray) -> int:
    """+1 or -1 (the sign of each turn) where the points, in order, go round a convex polygon; 0 where they cross."""
    edges = np.roll(px, -1, axis=0) - px
    nxt = np.roll(edges, -1, axis=0)
    turns = edges[:, 0] * nxt[:, 1] - edges[:, 1] * nxt[:, 0]
    return 1 if np.all(turns > 0) else -1 if np.all(turns < 0) else 0


def calibrate_from_markers(image: np.ndarray, field: FieldParams | None = None, *, camera: str = "",
                           camera_xyz: tuple[float, float, float] | None = None) -> FieldCalibration:
    """The homography from the corner markers (ids 1-4 on the field's corners) seen in one frame."""
    field = field or FieldParams()
    seen = detect_markers(image)
    where = markers.corner_positions(field)
    found = sorted(set(seen) & set(where))
    if len(found) < 4:
        missing = sorted(set(where) - set(seen))
        raise PerceptionError(f"field calibration: corner marker(s) {missing} not seen (found {found}); check that all "
                              "four corners are in view and lit, or give the corners by pixel (--corners)")
    pixels = np.array([seen[i].mean(axis=0) for i in found])
    # Each marker lies face up, its corners (as ArUco gives them) going round it the way corners 1-4 go round the
    # field seen from above: markers taped at each other's corners go round the other way, or cross (a homography
    # through four points fits them exactly, so its residual cannot tell).
    way = _way_round(pixels)
    if way == 0 or any(_way_round(seen[i]) != way for i in found):
        raise PerceptionError(f"field calibration: the corner markers do not go round the field in order "
                              f"({_CORNER_ORDER}): two are taped at each other's corner?")
    return _fit(pixels, np.array([where[i] for i in found]), (image.shape[1], image.shape[0]), "markers", camera,
                camera_xyz)


def calibrate_from_corners(pixels: Sequence[Sequence[float]], image_size: tuple[int, int],
                           field: FieldParams | None = None, *, camera: str = "",
                           camera_xyz: tuple[float, float, float] | None = None) -> FieldCalibration:
    """The homography from the field's four corners clicked (or read off) in a frame, in the corner markers' order:
    (-L/2, +W/2), (+L/2, +W/2), (+L/2, -W/2), (-L/2, -W/2)."""
    field = field or FieldParams()
    px = np.asarray(pixels, np.float64)
    if px.shape != (4, 2) or not np.all(np.isfinite(px)):
        raise ConfigError(f"--corners: expected four pixel positions 'u,v', got {pixels!r}")
    w, h = image_size
    outside = [k + 1 for k, (u, v) in enumerate(px) if not (0 <= u <= w and 0 <= v <= h)]
    if outside:  # a typo, or corners read off an image of another size
        raise ConfigError(f"--corners: corner(s) {outside} lie outside the {w}x{h} frame: {px.tolist()}")
    # A rectangle seen by a camera, its image mirrored or not, is a convex quadrilateral whose corners, in order, all
    # turn the same way: a crossed one has two corners swapped.
    if _way_round(px) == 0:
        raise ConfigError(f"--corners: the four corners do not go round the field in order ({_CORNER_ORDER}): "
                          "two are swapped?")
    where = markers.corner_positions(field)
    return _fit(px, np.array([where[i] for i in markers.CORNER_MARKER_IDS]), image_size, "corners", camera,
                camera_xyz)


def parse_corners(text: str) -> list[tuple[float, float]]:
    """`"u,v u,v u,v u,v"` -> four pixel positions; ConfigError otherwise."""
    try:
        pts = [tuple(float(v) for v in item.split(",")) for item in text.replace(";", " ").split()]
    except ValueError:
        pts = []
    if len(pts) != 4 or any(len(p) != 2 for p in pts):
        raise ConfigError(f"--corners: expected four 'u,v' pixel pairs separated by spaces, got {text!r}")
    return [(p[0], p[1]) for p in pts]


# -- frames ----------------------------------------------------------------------------------------------------------
def is_camera(source: int | str) -> bool:
    """A camera index or device, whose frame size is asked of its driver (a file or a stream holds its own)."""
    text = str(source)  # a camera index often arrives as text ("overhead:0?calib=...")
    return isinstance(source, int) or text.isdigit() or text.startswith("/dev/")


def is_live(source: int | str) -> bool:
    """A camera or a stream (frames queue up while nobody reads), as opposed to a file read at its own pace."""
    return is_camera(source) or "://" in str(source)


@contextlib.contextmanager
def _opencv_errors_only() -> Iterator[None]:
    """OpenCV's warnings held back: it warns once per backend it tries ("can't open camera by index") and when a
    stream's read times out, lines before ours that say no more. FFmpeg's own errors (refused, 404) still show."""
    cv_log = getattr(getattr(cv2, "utils", None), "logging", None)
    if cv_log is None:
        yield
        return
    level = cv_log.getLogLevel()
    cv_log.setLogLevel(cv_log.LOG_LEVEL_ERROR)
    try:
        yield
    finally:
        cv_log.setLogLevel(level)


def open_capture(source: int | str, *, timeout_s: float = 5.0, size: tuple[int, int] | None = None) -> Any:
    """`cv2.VideoCapture` for a camera index, a device, a file or a stream URL, with open and read time-outs. `size`
    (w, h) is asked of a camera (an index or a device): a driver opens one at its own default otherwise (OpenCV's V4L2
    backend at 640x480, whatever the camera can do); a file or stream gives the size it holds."""
    src: int | str = int(source) if isinstance(source, str) and source.isdigit() else source
    ms = max(1, round(timeout_s * 1000))  # 0 ms would be OpenCV's default, not no wait
    params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms]
    with _opencv_errors_only():
        cap = cv2.VideoCapture(src, cv2.CAP_FFMPEG, params) if "://" in str(src) else cv2.VideoCapture(src)
    if size is not None and cap.isOpened() and is_camera(src):
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, size[0])
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, size[1])
    if not cap.isOpened():
        cap.release()
        # A file or folder the operator named, there or not, is bad input (2); only a live source (a camera index or
        # device, a stream) that does not answer is a hardware fault (3): a camera unplugged or in use. An image
        # sequence's pattern (frame_%03d.png) names no one file, so it cannot be said to be missing.
        path = Path(str(source))
        if not is_live(source):
            if path.is_dir():
                raise ConfigError(f"camera {source!r}: is a folder, not an image or video file")
            if path.is_file():
                raise ConfigError(f"camera {source!r}: not an image or video file OpenCV can read")
            if "%" not in path.name:
                raise ConfigError(f"camera {source!r}: no such file (a camera is an index such as 0 or a "
                                  "/dev/video* device, a stream a URL)")
        raise DeviceLostError(f"camera {source!r}: cannot be opened (no such device, file or stream, or in use)")
    return cap


def _reported_fps(cap: Any) -> float | None:
    """The frame rate a capture reports, where it is a plausible camera's (streams may report 0 or 90000)."""
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS))
    except Exception:  # noqa: BLE001 - a capture-like object without properties (tests, adapters) reports nothing
        return None
    return fps if 1.0 <= fps <= 240.0 else None


class FrameReader:
    """The newest frame of a capture: a live source's queued frames are dropped first.

    A grab that returns at once (decoding included) is a frame that was already waiting; one that waits longer than
    `live_s`, and well longer than the quickest grab (decoding alone), is fresh (a 30 fps camera waits up to 33 ms,
    decoding a frame takes a few ms). A camera that reports a faster frame rate waits less for a fresh frame, so
    there the limit is half its frame period: at 60 fps a fresh frame comes within 16.7 ms, and a fixed 25 ms would
    take every frame for a queued one and drain `max_drop` frames (seconds) before each measurement. Frames
    queue only while nobody reads, so after a read at most the frames the camera made since can be waiting (at most
    `FPS_BOUND` a second, or 1.5x the reported rate): a read right after another stops there, where every grab waits
    for a fresh frame and none returns at once (it drained `max_drop`, 20 s of a 10 fps stream). Files are read in
    order. Failing reads, `read_attempts` in a row, mean the stream stopped: `DeviceLostError`.
    """

    FPS_BOUND = 60.0  # the most frames a second a camera is taken to deliver (or 1.5x its reported rate, if higher)

    def __init__(self, cap: Any, *, live: bool, name: str = "camera", live_s: float = 0.025, max_drop: int = 200,
                 read_attempts: int = 3, clock: Callable[[], float] = time.monotonic) -> None:
        self.cap, self.live, self.name = cap, live, name
        self.live_s, self.max_drop, self.read_attempts, self._clock = live_s, max_drop, read_attempts, clock
        self._max_fps = self.FPS_BOUND
        self._last_read: float | None = None  # when the last frame was taken (live sources)
        if live:
            fps = _reported_fps(cap)
            if fps is not None:
                self.live_s = min(self.live_s, 0.5 / fps)
                self._max_fps = max(self.FPS_BOUND, 1.5 * fps)

    def _grab(self) -> bool:
        with _opencv_errors_only():
            for _ in range(self.read_attempts):
                if self.cap.grab():
                    return True
        raise DeviceLostError(f"{self.name}: the stream stopped (no frame in {self.read_attempts} reads)")

    def latest(self) -> np.ndarray:
        if self.live:
            fastest = math.inf
            drop = self.max_drop
            if self._last_read is not None:
                drop = min(drop, math.ceil((self._clock() - self._last_read) * self._max_fps) + 2)
            for _ in range(drop):
                t0 = self._clock()
                self._grab()
                dt = self._clock() - t0
                # Decoding alone takes longer on a busy machine: a wait counts as fresh only well above it.
                if dt > max(self.live_s, 2.5 * fastest):
                    break
                fastest = min(fastest, dt)
        else:
            self._grab()
        return self._retrieve()

    def next(self) -> np.ndarray:
        """The frame after the current one (no dropping)."""
        self._grab()
        return self._retrieve()

    def _retrieve(self) -> np.ndarray:
        ok, frame = self.cap.retrieve()
        if not ok or frame is None:
            raise DeviceLostError(f"{self.name}: a frame could not be decoded")
        self._last_read = self._clock()
        return frame if frame.ndim == 3 else cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)


# -- the tracker -----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FrameView:
    """What one frame shows (field frame, m, rad); None = not seen."""

    robot_pose: tuple[float, float, float] | None
    tilt_deg: float | None
    ball_xy: tuple[float, float] | None
    marker_px: np.ndarray | None
    near_border: bool


def marker_tilt_deg(corners: np.ndarray) -> float:
    """How far a square marker is tilted from flat, from its four corners on the floor plane (m, in order round it).

    A square tilted by t about any axis in its plane projects (from above) to a parallelogram squeezed by cos t across
    that axis: the ratio of the singular values of the best linear map from the square to the corners. Unlike the
    area against the true one, it is blind to a uniform shrink: the contour's corners sit about half a pixel inside
    each edge, which read a standing robot's 22-pixel marker as tilted by about 25 deg.
    """
    square = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])
    shape, *_ = np.linalg.lstsq(square, corners - corners.mean(axis=0), rcond=None)
    small, large = sorted(np.linalg.svd(shape, compute_uv=False))
    return math.degrees(math.acos(min(1.0, small / large))) if large > 0 else 90.0


class OverheadTracker:
    """An overhead camera as a `PerceptionSource` (see the module docstring).

    `capture` is a `cv2.VideoCapture`-like object (grab/retrieve/release); `open_tracker` builds one from a spec.
    """

    def __init__(self, capture: Any, calibration: FieldCalibration, *, live: bool = True, name: str = "camera",
                 field: FieldParams | None = None, marker_id: int = markers.ROBOT_MARKER_ID,
                 marker_size_m: float = MARKER_SIZE_M, marker_height_m: float = MARKER_HEIGHT_M,
                 marker_offset_m: float | None = None, ball: ColorRange | None = None, ball_min_area_px: int = 6,
                 fall_tilt_deg: float = 50.0, fall_frames: int = 3, frames: int = 2, border_px: int = 25) -> None:
        if not 0 < fall_tilt_deg < 90:
            raise ConfigError(f"fall_tilt_deg: expected degrees in (0, 90), got {fall_tilt_deg!r}")
        for key, value in (("fall_frames", fall_frames), ("frames", frames)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{key}: expected a whole number >= 1, got {value!r}")
        # An id outside the dictionary is never seen, and a corner's would track that corner as the robot.
        free = [i for i in markers.MARKER_IDS if i not in markers.CORNER_MARKER_IDS]
        if isinstance(marker_id, bool) or not isinstance(marker_id, int) or marker_id not in free:
            raise ConfigError(f"marker_id: expected an id in {markers.MARKER_IDS[0]}-{markers.MARKER_IDS[-1]} other "
                              f"than the corners' {', '.join(map(str, markers.CORNER_MARKER_IDS))}, got {marker_id!r}")
        if not 0 < marker_size_m < math.inf:
            raise ConfigError(f"marker_size_m: expected metres > 0, got {marker_size_m!r}")
        if not (finite_number(marker_height_m) and 0 < marker_height_m <= MARKER_HEIGHT_MAX_M):
            raise ConfigError(f"marker_height_m: expected metres in (0, {MARKER_HEIGHT_MAX_M:g}], got "
                              f"{marker_height_m!r}")
        if marker_offset_m is not None and not (finite_number(marker_offset_m)
                                                and abs(marker_offset_m) <= MARKER_OFFSET_MAX_M):
            raise ConfigError(f"marker_offset_m: expected metres in [-{MARKER_OFFSET_MAX_M:g}, "
                              f"{MARKER_OFFSET_MAX_M:g}], got {marker_offset_m!r}")
        if calibration.camera_xyz is not None:
            which = f"field calibration {calibration.path}" if calibration.path else "field calibration"
            check_camera_clearance(calibration.camera_xyz, marker_height_m, f"{which}: camera_xyz")
        self.calibration, self.field = calibration, field or FieldParams()
        self.reader = FrameReader(capture, live=live, name=name)
        self.name = name
        self.marker_id, self.marker_size_m, self.marker_height_m = marker_id, marker_size_m, marker_height_m
        # Where the marker sits follows from its size unless it was mounted otherwise.
        self.marker_offset_m = marker_offset_for(marker_size_m) if marker_offset_m is None else marker_offset_m
        self.ball_range = ball or BALL_COLOUR
        self.ball_min_area_px = ball_min_area_px
        self.fall_tilt_deg, self.fall_frames, self.frames, self.border_px = fall_tilt_deg, fall_frames, frames, border_px
        self._votes = 0
        self._seen = False
        self._last_near_border = False
        self._checked_size = False
        self.last_frame: np.ndarray | None = None
        self.last_view: FrameView | None = None
        self._window = True  # the live view also opens a window, where OpenCV has windows

    # -- one frame --------------------------------------------------------------------------------------------------
    def _check_size(self, frame: np.ndarray) -> None:
        size = (frame.shape[1], frame.shape[0])
        if size != tuple(self.calibration.image_size):
            w, h = self.calibration.image_size
            which = " ".join(filter(None, ("field calibration", self.calibration.path,
                                           f"(made on {self.calibration.camera})" if self.calibration.camera else "")))
            raise ConfigError(f"{which} is for a {w}x{h} camera, but "
                              f"{self.name} gives {size[0]}x{size[1]} frames: calibrate this camera "
                              "(python -m tasks.hardware calibrate-field)")
        self._checked_size = True

    def _ball(self, frame: np.ndarray) -> tuple[float, float] | None:
        """The largest blob of the ball's colour that is about the ball's size on the floor and roughly round."""
        hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
        mask = self.ball_range.mask(hsv)
        n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        best, best_area = None, 0
        diameter = 2.0 * self.field.ball_radius
        for i in range(1, n):
            area, bw, bh = stats[i, cv2.CC_STAT_AREA], stats[i, cv2.CC_STAT_WIDTH], stats[i, cv2.CC_STAT_HEIGHT]
            if area < self.ball_min_area_px or area <= best_area or area < 0.4 * bw * bh \
                    or max(bw, bh) > 2.5 * min(bw, bh):
                continue
            u, v = centroids[i]
            ends = self.calibration.to_field(np.array([[u - 0.5 * bw, v], [u + 0.5 * bw, v], [u, v - 0.5 * bh],
                                                       [u, v + 0.5 * bh]]), self.field.ball_radius)
            size = max(np.linalg.norm(ends[1] - ends[0]), np.linalg.norm(ends[3] - ends[2]))
            if 0.4 * diameter <= size <= 2.0 * diameter:  # goal frames, shadows and shoes are other sizes
                best, best_area = i, area
        if best is None:
            return None
        xy = self.calibration.to_field(centroids[best][None], self.field.ball_radius)[0]
        return float(xy[0]), float(xy[1])

    def view(self, frame: np.ndarray) -> FrameView:
        """The robot's pose and tilt, and the ball, in one BGR frame."""
        if not self._checked_size:
            self._check_size(frame)
        found = detect_markers(frame).get(self.marker_id)
        ball = self._ball(frame)
        if found is None:
            return FrameView(None, None, ball, None, False)
        h, w = frame.shape[:2]
        b = self.border_px
        near = bool(np.any(found[:, 0] < b) or np.any(found[:, 0] > w - b) or np.any(found[:, 1] < b)
                    or np.any(found[:, 1] > h - b))
        corners = self.calibration.to_field(found, self.marker_height_m)
        centre = corners.mean(axis=0)
        front = 0.5 * (corners[0] + corners[1]) - centre
        heading = math.atan2(front[1], front[0])
        centre = centre - self.marker_offset_m * np.array([math.cos(heading), math.sin(heading)])
        return FrameView((float(centre[0]), float(centre[1]), heading), marker_tilt_deg(corners), ball, found, near)

    def live_view(self, targets: dict[str, tuple[float, float]], path: str | Path) -> Path:
        """The newest frame with where things should go (`targets`, field m: "ball", "robot") drawn as white rings and
        what is seen now (the ball in orange, the robot's marker in green), written to `path` (PNG, atomically) and, where
        a display exists, shown in a window. For the operator at the reset prompt."""
        frame = self.reader.latest().copy()
        seen = self.view(frame)
        h = frame.shape[0]
        radius = max(6, h // 60)
        for name, xy in targets.items():
            u, v = self.calibration.to_image(np.array([xy]))[0]
            cv2.circle(frame, (round(u), round(v)), radius, (255, 255, 255), max(2, radius // 4))
            cv2.putText(frame, name, (round(u) + radius, round(v) - radius), cv2.FONT_HERSHEY_SIMPLEX, h / 1000,
                        (255, 255, 255), 2)
        if seen.ball_xy is not None:
            u, v = self.calibration.to_image(np.array([seen.ball_xy]))[0]
            cv2.circle(frame, (round(u), round(v)), radius // 2, (0, 140, 255), -1)
        if seen.marker_px is not None:
            cv2.polylines(frame, [np.round(seen.marker_px).astype(np.int32)], True, (0, 255, 0), 2)
        ok, png = cv2.imencode(".png", frame)
        if not ok:  # pragma: no cover - OpenCV always encodes a BGR image
            raise PerceptionError(f"{self.name}: the live view could not be encoded")
        path = atomic.write_bytes(path, png.tobytes())
        if self._window and (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
                             or sys.platform in ("win32", "darwin")):
            try:
                cv2.imshow("robosapien: reset", frame)
                cv2.waitKey(1)
            except cv2.error as exc:  # the project's opencv-python-headless has no windows: the PNG is the view
                self._window = False
                log.warning("no live-view window (%s); the view is written to %s", str(exc).strip().splitlines()[-1],
                            path)
        return path

    # -- PerceptionSource -------------------------------------------------------------------------------------------
    def reset(self, task: str, episode: int) -> None:
        self._votes, self._seen = 0, False

    def measure(self) -> Measurement:
        views = []
        frame = self.reader.latest()
        for i in range(self.frames):
            if i:
                frame = self.reader.next()
            views.append(self.view(frame))
        self.last_frame, self.last_view = frame, views[-1]
        pose = next((v.robot_pose for v in reversed(views) if v.robot_pose is not None and
                     v.tilt_deg is not None and v.tilt_deg <= self.fall_tilt_deg), None)
        ball = next((v.ball_xy for v in reversed(views) if v.ball_xy is not None), None)
        for v in views:
            lost = v.robot_pose is None
            if lost and self._seen and self._last_near_border:
                raise PerceptionError(f"overhead tracker: lost the robot's marker (id {self.marker_id}) at the edge "
                                      f"of {self.name}'s view: the robot walked out of the picture")
            tilted = v.tilt_deg is not None and v.tilt_deg > self.fall_tilt_deg
            self._votes = self._votes + 1 if (tilted or (lost and self._seen)) else 0
            if not lost:
                self._seen, self._last_near_border = True, v.near_border
        if not self._seen:
            raise PerceptionError(f"overhead tracker: the robot's marker (id {self.marker_id}) is not in {self.name}'s "
                                  "view (is it mounted, lit and inside the calibrated field?)")
        fallen = self._votes >= self.fall_frames
        if fallen:
            outcome = "fall"
        elif ball is not None:
            outcome = ball_event(np.array(ball), self.field) or "none"
        else:
            outcome = None
        return Measurement(robot_pose=pose, ball_xy=ball, fallen=fallen, outcome=outcome)

    def close(self) -> None:
        self.reader.cap.release()


# -- the spec ----------------------------------------------------------------------------------------------------------
_SPEC_KEYS = {"calib": str, "marker": int, "marker_size": float, "marker_height": float, "marker_offset": float,
              "fall_tilt": float,
              "fall_frames": int, "frames": int, "timeout": float}


def parse_tracker_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """`overhead:SOURCE?calib=FILE[&marker=0&marker_size=0.08&marker_height=0.36&marker_offset=-0.06&fall_tilt=50
    &fall_frames=3&frames=2&timeout=5]` (timeout: seconds a stream may stay silent before it counts as stopped).

    The tracker's parameters are the last `?...` part when it holds `calib` or only the tracker's keys (a stream URL
    keeps its own query otherwise); there, any other key is a typo, refused by name."""
    if not isinstance(spec, str) or not spec.startswith("overhead:"):
        raise ConfigError(f"--tracker: expected 'overhead:SOURCE?calib=FILE', got {spec!r}")
    rest = spec[len("overhead:"):]
    source, params = rest, {}
    if "?" in rest:
        head, _, query = rest.rpartition("?")
        pairs = parse_qsl(query, keep_blank_values=True)
        if pairs and (all(k in _SPEC_KEYS for k, _ in pairs) or any(k == "calib" for k, _ in pairs)):
            source = head
            for key, value in pairs:
                if key not in _SPEC_KEYS:
                    raise ConfigError(f"--tracker {spec!r}: unknown parameter {key!r}; expected one of "
                                      f"{', '.join(_SPEC_KEYS)}")
                if key == "timeout":  # the links' rule for seconds; OpenCV takes it in whole milliseconds
                    params[key] = seconds(f"--tracker: {key}", value)
                    continue
                try:
                    params[key] = _SPEC_KEYS[key](value)
                except ValueError:
                    kind = {int: "a whole number", float: "a number"}.get(_SPEC_KEYS[key], "text")
                    raise ConfigError(f"--tracker: {key}: expected {kind}, got {value!r}") from None
    if not source:
        raise ConfigError(f"--tracker {spec!r}: the camera source goes after 'overhead:' (0, /dev/video0, a file, "
                          "http://...)")
    if "calib" not in params:
        raise ConfigError(f"--tracker {spec!r}: calib=FILE is needed (python -m tasks.hardware calibrate-field)")
    return source, params


def open_tracker(spec: str, *, field: FieldParams | None = None, capture: Any = None) -> OverheadTracker:
    """An `OverheadTracker` from a spec (see `parse_tracker_spec`); `capture` overrides the opened source (tests)."""
    source, params = parse_tracker_spec(spec)
    calib = load_field_calibration(params["calib"])
    kw: dict[str, Any] = {}
    spec_key = {}  # the tracker's keyword -> the spec's key, to name what the operator typed
    for key, arg in (("marker", "marker_id"), ("marker_size", "marker_size_m"), ("marker_height", "marker_height_m"),
                     ("marker_offset", "marker_offset_m"),
                     ("fall_tilt", "fall_tilt_deg"), ("fall_frames", "fall_frames"), ("frames", "frames")):
        spec_key[arg] = key
        if key in params:
            kw[arg] = params[key]
    try:  # the values' checks are the tracker's, made before the camera is opened
        OverheadTracker(None, calib, live=False, field=field, **kw)
    except ConfigError as e:
        arg, sep, rest = str(e).partition(":")
        raise ConfigError(f"--tracker: {spec_key.get(arg, arg)}{sep}{rest}") from None
    # A camera is asked for the frame size it was calibrated at (the frames are checked against it all the same).
    cap = capture if capture is not None else open_capture(source, timeout_s=params.get("timeout", 5.0),
                                                           size=calib.image_size)
    try:
        return OverheadTracker(cap, calib, live=is_live(source), name=f"camera {source!r}", field=field, **kw)
    except BaseException:
        cap.release()
        raise
