"""A real head camera: the robot environment's perception source, and checkerboard calibration.

    python -m tasks.perception.real calibrate --images DIR --out head_cam.json [--board 9x6] [--square 0.025]
    python -m tasks.perception.real measure --camera 0 --calib head_cam.json [--frames 10]

(exit status 2 for bad input, 3 for a camera that cannot be opened or read, 1 on Ctrl-C, as in tasks.hardware)

    env = make_robot_env("serial:///dev/ttyUSB0", perception="camera:0?calib=head_cam.json", fallback=OperatorConsole())
    src = CameraSource(0, "head_cam.json")   # the source alone: 0, a URL or a file pattern that cv2.VideoCapture opens

`CameraSource` implements `tasks.hardware.perception.PerceptionSource`: each `measure()` takes the newest frame (older,
buffered frames are dropped first: the robot walked while they were taken), finds the ball, both goals' posts (yellow
and blue, one detector) and the white field markings, and returns a `Measurement` with `ball_ego`, `left_post_ego`,
`right_post_ego`, `own_left_post_ego`, `own_right_post_ego` (None where not seen) and `line_points_ego` (the markings'
ground points, found by the simulated camera's own code, tasks/perception/lines.py, through this calibration's
intrinsics, distortion and mounting); the robot environment's world model fuses them with the executed actions'
odometry. The posts are labelled with the world model's predicted pose (`set_prior`, as the simulated camera labels
them with its belief); without one a single post cannot be told left from right and is left out, and two posts are
labelled as seen from the field side of their goal line.

The calibration file is JSON: `image_size` [w, h], `camera_matrix` 3x3, `dist_coeffs` (OpenCV order), and optionally
`extrinsics` (position_trunk_m, pitch_down_deg, yaw_deg, roll_deg, trunk_height_m; default: the model's `head_cam`) and
`detector` (colour ranges and blob limits, tasks/perception/detect.py `DetectorConfig`), since real lighting differs.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from robosapien_io import atomic
from robosapien_io.args import Parser, int_at_least, number_in
from robosapien_io.checks import finite_number
from tasks.field import FieldParams
from tasks.hardware.errors import (
    EXIT_BAD_INPUT,
    ConfigError,
    DeviceLostError,
    HardwareError,
    OperatorAbort,
    PerceptionError,
    exit_status,
)
from tasks.hardware.perception import Measurement
from tasks.hardware.tracker import FrameReader, is_live, open_capture
from tasks.perception.camera import CameraConfigError, CameraModel, Extrinsics, Intrinsics, Upright, check_monotonic, read_json
from tasks.perception.detect import DetectorConfig, FrameError, detect
from tasks.perception.ego import EgoMeasurement, Limits, ego_measurement, post_priors
from tasks.perception.lines import LineConfig, line_points

_LINES = LineConfig()  # the simulated camera's defaults (tasks/perception/sim.py)
# The reprojection error (px) above which a chessboard calibration is suspect: an assumption, the common rule of thumb
# (sub-pixel corners on a flat, sharp board give a few tenths of a pixel).
RMS_WARN_PX = 1.0
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
_CALIB_KEYS = {"image_size", "camera_matrix", "dist_coeffs", "extrinsics", "detector", "rms_px", "images_used",
               "images_rejected", "board", "square_m", "created"}


def model_extrinsics() -> Extrinsics:
    """The head camera's pose on the trunk, from the robot's MJCF (`head_cam` in models/robosapien/robosapien.xml)."""
    import mujoco

    from tasks.assets import model_path
    from tasks.perception.camera import from_mujoco

    model = mujoco.MjModel.from_xml_path(str(model_path("robosapien", "robosapien.xml")))
    return from_mujoco(model, "head_cam").extrinsics


def _intrinsics(data: dict[str, Any], where: str) -> Intrinsics:
    """The lens of a calibration, checked: CameraConfigError naming `where` for one this project cannot use."""
    intr = Intrinsics.from_dict(data, where)
    if intr.dist:  # as for the simulated lens: a model that folds inside the image would map two rays to one pixel
        check_monotonic(intr.dist, min(89.0, intr.max_ray_angle_deg() + 1.0), where)
    return intr


def load_calibration(path: str | Path) -> tuple[Intrinsics, Extrinsics | None, DetectorConfig | None]:
    """Intrinsics, and the optional extrinsics and detector settings, from a calibration JSON file."""
    data = read_json(path, "calibration")
    where = f"calibration file {path}"
    if str(data.get("schema", "")).startswith("robosapien-field-calibration/"):
        raise CameraConfigError(f"{where}: is the overhead camera's field calibration (python -m tasks.hardware "
                                "calibrate-field, for --tracker); the head camera needs one from "
                                "`python -m tasks.perception.real calibrate`")
    unknown = sorted(set(data) - _CALIB_KEYS)
    if unknown:
        raise CameraConfigError(f"{where}: unknown field(s) {unknown}; expected some of {sorted(_CALIB_KEYS)}")
    intr = _intrinsics(data, where)
    ex = Extrinsics.from_dict(data["extrinsics"], f"{where}: extrinsics") if "extrinsics" in data else None
    try:
        det = DetectorConfig.from_dict(data["detector"], f"{where}: detector") if "detector" in data else None
    except ValueError as e:
        raise CameraConfigError(str(e)) from None
    return intr, ex, det


class CalibrationMismatchError(ConfigError, CameraConfigError):
    """The calibration does not fit the camera's frames (another aspect ratio): bad input for both error families,
    `tasks.hardware`'s (the command lines' exit 2) and the camera model's."""


class CameraSource:
    """A `cv2.VideoCapture` camera as a `PerceptionSource` (see the module docstring).

    `device`: a camera index, or anything VideoCapture opens (a URL, a video file, an image pattern like
    "frames/%03d.png"). `calibration`: a calibration JSON path, or Intrinsics. `capture` builds the capture object
    (injectable for tests; default cv2.VideoCapture). `flush`: buffered frames dropped before each measurement.
    `lines`: the white markings' detection (the simulated camera's defaults), or None to measure no line points.
    """

    def __init__(self, device: int | str, calibration: str | Path | Intrinsics, *, extrinsics: Extrinsics | None = None,
                 detector: DetectorConfig | None = None, limits: Limits | None = None, field: FieldParams | None = None,
                 capture: Callable[[Any], Any] | None = None, flush: int = 0, read_attempts: int = 3,
                 lines: LineConfig | None = _LINES) -> None:
        if isinstance(calibration, Intrinsics):
            intr, ex_file, det_file = calibration, None, None
            self._calibration_name = "the given intrinsics"
        else:
            intr, ex_file, det_file = load_calibration(calibration)
            self._calibration_name = f"calibration file {calibration}"
        if isinstance(flush, bool) or not isinstance(flush, int) or flush < 0:
            raise ValueError(f"CameraSource flush: expected an integer >= 0, got {flush!r}")
        if isinstance(read_attempts, bool) or not isinstance(read_attempts, int) or read_attempts < 1:
            raise ValueError(f"CameraSource read_attempts: expected an integer >= 1, got {read_attempts!r}")
        self.device = int(device) if isinstance(device, str) and device.isdigit() else device
        self.intrinsics = intr
        self.extrinsics = extrinsics or ex_file or model_extrinsics()
        self.detector = detector or det_file or DetectorConfig()
        self.limits = limits or Limits()
        self.lines = lines
        self.field = field or FieldParams()
        self.flush, self.read_attempts = flush, read_attempts
        self._camera: CameraModel | None = None
        self._upright: Upright | None = None
        self.last_frame: np.ndarray | None = None
        self.last_ego: EgoMeasurement | None = None
        self.prior_pose: np.ndarray | None = None  # set_prior: labels the posts; None: from the field side
        if capture is None:  # with the tracker's open and read time-outs, so a stalled stream is found in seconds
            try:
                self._cap = open_capture(self.device)
            except DeviceLostError as e:
                raise PerceptionError(f"camera {self.device!r}: cannot be opened (no such device, URL or file, or it "
                                      "is in use)") from e
        else:
            self._cap = capture(self.device)
        if self._cap is None or not self._cap.isOpened():
            raise PerceptionError(f"camera {self.device!r}: cannot be opened (no such device, URL or file, or it is in "
                                  "use)")
        self._reader = FrameReader(self._cap, live=True, name=f"camera {self.device!r}",
                                   read_attempts=read_attempts) if is_live(self.device) else None

    def _model_for(self, width: int, height: int) -> CameraModel:
        cam = self._camera
        if cam is None or (cam.intrinsics.width, cam.intrinsics.height) != (width, height):
            intr = self.intrinsics
            if (intr.width, intr.height) != (width, height):
                try:
                    intr = intr.scaled(width, height)
                except CameraConfigError as e:  # found at the first frame: a HardwareError, so one line and exit 2
                    raise CalibrationMismatchError(f"{self._calibration_name} for camera {self.device!r}: {e}") \
                        from None
            cam = self._camera = CameraModel(intr, self.extrinsics)
            self._upright = Upright(cam)
        return cam

    def read(self) -> np.ndarray:
        """The newest frame as RGB (H x W x 3 uint8), or a PerceptionError."""
        if self._cap is None:
            raise PerceptionError(f"camera {self.device!r}: closed")
        for _ in range(self.flush):
            self._cap.grab()
        problem = "no frame"
        for _ in range(self.read_attempts):
            if self._reader is not None:
                # A live camera or stream: the frames queued while the robot walked are dropped (the tracker's reader).
                try:
                    ok, frame = True, self._reader.latest()
                except DeviceLostError as e:
                    raise PerceptionError(str(e)) from None
            else:
                ok, frame = self._cap.read()
            if not ok or frame is None:
                continue
            if frame.ndim == 2:
                frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
            try:
                bgr = np.ascontiguousarray(frame)
                if bgr.dtype != np.uint8 or bgr.ndim != 3 or bgr.shape[2] not in (3, 4):
                    raise FrameError(f"expected an 8-bit colour frame, got dtype {bgr.dtype}, shape {bgr.shape}")
                return cv2.cvtColor(bgr, cv2.COLOR_BGRA2RGB if bgr.shape[2] == 4 else cv2.COLOR_BGR2RGB)
            except FrameError as e:
                problem = str(e)
        raise PerceptionError(f"camera {self.device!r}: {problem} after {self.read_attempts} attempt(s)")

    def ego(self, image: np.ndarray, prior_pose: Any = None) -> EgoMeasurement:
        """Egocentric ball, posts and field-marking points in an RGB frame; `prior_pose` (x, y, heading, a world
        model's prediction) labels the posts as the simulated camera's belief does (None: from the field side)."""
        cam = self._model_for(image.shape[1], image.shape[0])
        det = detect(image, self.detector, self._upright)
        ego = ego_measurement(det, cam, ball_radius=self.field.ball_radius, post_radius=self.field.post_radius,
                              goal_width=self.field.goal_width, post_height=self.field.goal_height, limits=self.limits,
                              **post_priors(prior_pose, self.field))
        if self.lines is None:
            return ego
        return dataclasses.replace(ego, line_points=line_points(image, cam, self.lines))

    # -- PerceptionSource --------------------------------------------------------------------------------------------
    def reset(self, task: str, episode: int) -> None:
        self.last_frame, self.last_ego, self.prior_pose = None, None, None

    def set_prior(self, pose: Any) -> None:
        """The pose the next measurement's posts are labelled with (the robot environment's world model sets it)."""
        self.prior_pose = None if pose is None else np.asarray(pose, dtype=np.float64)

    def measure(self) -> Measurement:
        img = self.read()
        ego = self.ego(img, self.prior_pose)
        self.last_frame, self.last_ego = img, ego
        return Measurement(ball_ego=None if ego.ball is None else ego.ball.xy,
                           left_post_ego=None if ego.left_post is None else ego.left_post.xy,
                           right_post_ego=None if ego.right_post is None else ego.right_post.xy,
                           own_left_post_ego=None if ego.own_left_post is None else ego.own_left_post.xy,
                           own_right_post_ego=None if ego.own_right_post is None else ego.own_right_post.xy,
                           line_points_ego=None if ego.line_points is None else ego.line_points)

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


# -- calibration -------------------------------------------------------------------------------------------------------
def _parse_board(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"board: expected COLSxROWS inner corners like 9x6, got {text!r}") from None
    if cols < 2 or rows < 2:
        raise argparse.ArgumentTypeError(f"board: need at least 2x2 inner corners, got {text!r}")
    return cols, rows


SQUARE_MAX_M = 1.0  # m: a checkerboard's square, at most (a printed board's are a few centimetres)


def calibrate(images: str | Path, board: tuple[int, int] = (9, 6), square_m: float = 0.025, *,
              min_images: int = 5) -> dict[str, Any]:
    """Intrinsics from checkerboard photos in folder `images` (`board` = inner corners, columns x rows).

    Returns the calibration file's content (see the module docstring) with `rms_px`, the reprojection error.
    """
    folder = Path(images)
    if not folder.is_dir():
        raise CameraConfigError(f"calibration images: folder not found: {folder}")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise CameraConfigError(f"calibration images: no image files ({', '.join(IMAGE_SUFFIXES)}) in {folder}")
    if not (finite_number(square_m) and 0 < square_m <= SQUARE_MAX_M):  # inf had reached OpenCV's solver
        raise CameraConfigError(f"calibration: square size must be in (0, {SQUARE_MAX_M:g}] m, got {square_m!r}")
    cols, rows = board
    grid = np.zeros((cols * rows, 3), np.float32)
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_m
    obj, img_pts, used, rejected = [], [], [], []
    size: tuple[int, int] | None = None
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)
    for f in files:
        gray = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise CameraConfigError(f"calibration images: cannot read {f} as an image")
        if size is None:
            size = (gray.shape[1], gray.shape[0])
        elif size != (gray.shape[1], gray.shape[0]):
            raise CameraConfigError(f"calibration images: {f} is {gray.shape[1]}x{gray.shape[0]}, the first image was "
                                    f"{size[0]}x{size[1]}; all must have one size")
        found, corners = cv2.findChessboardCorners(gray, (cols, rows),
                                                   cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not found:
            rejected.append(f.name)
            continue
        corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria)
        obj.append(grid)
        img_pts.append(corners)
        used.append(f.name)
    if len(used) < max(min_images, 1):  # OpenCV needs at least one view of the board
        raise CameraConfigError(
            f"calibration: the {cols}x{rows} board was found in {len(used)} of {len(files)} images in {folder}, "
            f"need at least {min_images} (not found in: {', '.join(rejected[:10])}"
            f"{' ...' if len(rejected) > 10 else ''}); check --board (inner corners) and the lighting")
    assert size is not None
    rms, k, dist, _, _ = cv2.calibrateCamera(obj, img_pts, size, None, None)
    data = {"image_size": [int(size[0]), int(size[1])], "camera_matrix": np.asarray(k).tolist(),
            "dist_coeffs": np.asarray(dist).reshape(-1).tolist(), "rms_px": float(rms), "images_used": used,
            "images_rejected": rejected, "board": [cols, rows], "square_m": float(square_m),
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
    # The checks `load_calibration` makes, here: a fit it would refuse is not written (a few views of the board, all
    # near the centre, leave the distortion free to fold the image's edges).
    _intrinsics(data, f"calibration from {len(used)} images in {folder} (rms {rms:.2f} px; use more views of the "
                      "board, some in the frame's corners)")
    return data


def _write_json(path: Path, data: dict[str, Any]) -> None:
    atomic.write_json(path, data, sort_keys=False)


def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="python -m tasks.perception.real",
                description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("calibrate", help="intrinsics from checkerboard images")
    c.add_argument("--images", type=Path, required=True, help="folder of checkerboard photos")
    c.add_argument("--out", type=Path, required=True, help="calibration JSON to write")
    c.add_argument("--board", type=_parse_board, default=(9, 6), help="inner corners COLSxROWS (default 9x6)")
    c.add_argument("--square", type=number_in(0.0, SQUARE_MAX_M, low_open=True), default=0.025,
                   help="square size in metres (default 0.025)")
    c.add_argument("--min-images", type=int_at_least(1), default=5, help="images the board must be found in (default 5)")
    m = sub.add_parser("measure", help="print the camera's measurements as JSON lines")
    m.add_argument("--camera", required=True, help="camera index, URL or file VideoCapture opens")
    m.add_argument("--calib", type=Path, required=True, help="the head camera's calibration JSON (calibrate --out)")
    m.add_argument("--frames", type=int_at_least(1), default=10, help="measurements to print (default 10)")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "calibrate":
            try:  # before the board search, not after it
                atomic.check_writable_file(args.out, choose="choose another --out")
            except atomic.OutputPathError as e:
                raise CameraConfigError(f"--out {e}") from None
            data = calibrate(args.images, args.board, args.square, min_images=args.min_images)
            try:
                _write_json(args.out, data)
            except OSError as e:
                raise CameraConfigError(f"--out {args.out}: cannot be written ({e.strerror or e})") from None
            k = data["camera_matrix"]
            w, h = data["image_size"]
            print(f"wrote {args.out}: {w}x{h}, fx {k[0][0]:.1f} fy {k[1][1]:.1f}"
                  f" cx {k[0][2]:.1f} cy {k[1][2]:.1f}, rms {data['rms_px']:.3f} px, {len(data['images_used'])} images "
                  f"used, {len(data['images_rejected'])} rejected")
            if data["rms_px"] > RMS_WARN_PX:
                print(f"note: an rms of {data['rms_px']:.2f} px is high (a good calibration gives under "
                      f"{RMS_WARN_PX:g} px): check that the board is flat and sharp in every image", file=sys.stderr)
        else:
            src = CameraSource(args.camera, args.calib)
            try:
                for _ in range(args.frames):
                    print(src.measure().to_json(), flush=True)
            finally:
                src.close()
    except CameraConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except HardwareError as e:  # the camera missing or its stream stopped: a fault, as in python -m tasks.hardware
        status = exit_status(e)
        print(f"{'error' if status == EXIT_BAD_INPUT else 'hardware error'}: {e}", file=sys.stderr)
        return status
    except KeyboardInterrupt:
        print("stopped: interrupted", file=sys.stderr)
        return exit_status(OperatorAbort())
    return 0


if __name__ == "__main__":
    sys.exit(main())
