"""The head camera's geometry: pinhole intrinsics (with optional lens distortion), extrinsics relative to the robot's
trunk, and back-projection of pixels onto horizontal planes in the robot's egocentric ground frame.

Frames:
- camera (OpenCV convention): x right, y down, z along the optical axis; pixel (u, v) with (0, 0) the centre of the
  top-left pixel, so a W x H image's centre is ((W - 1) / 2, (H - 1) / 2);
- trunk: the `trunk` body's frame (x forward, y left, z up);
- ego: the ground frame the state's egocentric variables use (tasks/state.py): origin on the floor below the trunk,
  x along the trunk's heading, y to its left, z up. The trunk sits `trunk_height` above it, tilted by `trunk_roll` /
  `trunk_pitch` (0 for the standing robot; the simulation may pass the true attitude, as an IMU would).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robosapien_io import atomic

# Camera axes (x right, y down, z forward) expressed in the trunk frame for a camera looking straight ahead, level.
_R0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
# MuJoCo cameras look along -z with y up; the OpenCV frame flips y and z.
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])
_UNDISTORT_CRITERIA = (3, 50, 1e-10)  # cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, iterations, epsilon


class CameraConfigError(ValueError):
    """A camera model, calibration file or extrinsics description that cannot be used."""


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _finite(name: str, value: Any, where: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise CameraConfigError(f"{where}: {name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise CameraConfigError(f"{where}: {name} must be finite, got {value!r}")
    return out


F_MIN, F_MAX = 0.05, 100.0  # focal length bounds, in units of the image's larger side (Intrinsics)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a width x height image; `dist` are OpenCV's (k1, k2, p1, p2[, k3, ...]) coefficients."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        where = "camera intrinsics"
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v <= 0:
                raise CameraConfigError(f"{where}: {name} must be a positive integer (pixels), got {v!r}")
        for name in ("fx", "fy", "cx", "cy"):
            object.__setattr__(self, name, _finite(name, getattr(self, name), where))
        if self.fx <= 0 or self.fy <= 0:
            raise CameraConfigError(f"{where}: focal lengths must be > 0 pixels, got fx={self.fx}, fy={self.fy}")
        # Bounds no lens comes near, that keep the level view's image finite: a field of view between about 0.6 and
        # 180 degrees across the larger side (a fisheye's 180 is about 0.3 of it), the principal point in the image.
        side = max(self.width, self.height)
        if not (F_MIN * side <= self.fx <= F_MAX * side and F_MIN * side <= self.fy <= F_MAX * side):
            raise CameraConfigError(f"{where}: focal lengths must be {F_MIN:g} to {F_MAX:g} x the image's larger side "
                                    f"({side} px), got fx={self.fx}, fy={self.fy}")
        if not (-0.5 <= self.cx <= self.width - 0.5 and -0.5 <= self.cy <= self.height - 0.5):
            raise CameraConfigError(f"{where}: the principal point must lie in the {self.width} x {self.height} "
                                    f"image, got cx={self.cx}, cy={self.cy}")
        dist = tuple(_finite("dist", d, where) for d in self.dist)
        if len(dist) not in (0, 4, 5, 8, 12, 14):
            raise CameraConfigError(f"{where}: dist must have 0, 4, 5, 8, 12 or 14 coefficients, got {len(dist)}")
        object.__setattr__(self, "dist", dist)

    @classmethod
    def from_fovy(cls, width: int, height: int, fovy_deg: float, dist: tuple[float, ...] = ()) -> Intrinsics:
        """Square pixels, centred principal point, vertical field of view `fovy_deg` (MuJoCo's `fovy`).

        With radial distortion `dist` (OpenCV's k1, k2, p1, p2[, k3]; p1 = p2 = 0), `fovy_deg` is the lens's field of
        view between the top and bottom image edges, and the focal length is the one that puts those rays there.
        """
        fovy = _finite("fovy_deg", fovy_deg, "camera intrinsics")
        if not 0.0 < fovy < 180.0:
            raise CameraConfigError(f"camera intrinsics: fovy_deg must be in (0, 180), got {fovy_deg!r}")
        r = math.tan(math.radians(0.5 * fovy))
        scale = radial_factor(dist, r)
        if scale <= 0:
            raise CameraConfigError(f"camera intrinsics: distortion {tuple(dist)} folds the image inside fovy {fovy}")
        f = 0.5 * height / (r * scale)
        return cls(width, height, f, f, 0.5 * (width - 1), 0.5 * (height - 1), tuple(dist))

    def max_ray_angle_deg(self) -> float:
        """The largest angle (deg) between the optical axis and a ray through the image's border (its corners)."""
        w, h, n = self.width, self.height, 33
        us, vs = np.linspace(-0.5, w - 0.5, n), np.linspace(-0.5, h - 0.5, n)
        border = np.concatenate([np.stack([us, np.full(n, -0.5)], 1), np.stack([us, np.full(n, h - 0.5)], 1),
                                 np.stack([np.full(n, -0.5), vs], 1), np.stack([np.full(n, w - 0.5), vs], 1)])
        rays = self.rays(border)
        return float(np.degrees(np.arctan(np.hypot(rays[:, 0], rays[:, 1])).max()))

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovx_deg(self) -> float:
        """Angle between the rays through the left and right image edges, at the centre row (distortion included)."""
        ray = self.rays(np.array([[-0.5, self.cy], [self.width - 0.5, self.cy]]))
        return math.degrees(math.atan(-ray[0, 0]) + math.atan(ray[1, 0]))

    @property
    def fovy_deg(self) -> float:
        """Angle between the rays through the top and bottom image edges, at the centre column."""
        ray = self.rays(np.array([[self.cx, -0.5], [self.cx, self.height - 0.5]]))
        return math.degrees(math.atan(-ray[0, 1]) + math.atan(ray[1, 1]))

    def scaled(self, width: int, height: int) -> Intrinsics:
        """The same lens at another resolution of the same aspect ratio (a calibration made at another size)."""
        sx, sy = width / self.width, height / self.height
        if abs(sx - sy) > 1e-3 * max(sx, sy):
            raise CameraConfigError(
                f"camera intrinsics: calibrated for {self.width}x{self.height}, cannot be scaled to {width}x{height} "
                "(aspect ratio differs); calibrate at this resolution")
        # Pixel centres sit at integer coordinates, so scaling acts on (c + 0.5).
        return Intrinsics(width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                          (self.cy + 0.5) * sy - 0.5, self.dist)

    def rays(self, uv: np.ndarray) -> np.ndarray:
        """Undistorted ray directions (x/z, y/z, 1) in the camera frame for pixels uv (..., 2)."""
        uv = np.asarray(uv, dtype=np.float64)
        if any(self.dist):
            import cv2

            # A wide lens's edges need more than undistortPoints' default 5 fixed-point iterations.
            pts = cv2.undistortPointsIter(uv.reshape(-1, 1, 2), self.matrix, np.asarray(self.dist), None, None,
                                          _UNDISTORT_CRITERIA).reshape(uv.shape)
        else:
            pts = np.stack([(uv[..., 0] - self.cx) / self.fx, (uv[..., 1] - self.cy) / self.fy], axis=-1)
        return np.concatenate([pts, np.ones(pts.shape[:-1] + (1,))], axis=-1)

    def project(self, pts_cam: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) of camera-frame points (..., 3) with z > 0 (NaN where z <= 0)."""
        p = np.asarray(pts_cam, dtype=np.float64)
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = np.where((z > 0)[..., None], p[..., :2] / z[..., None], np.nan)
        if any(self.dist):
            import cv2

            flat = np.concatenate([xy.reshape(-1, 2), np.ones((xy.reshape(-1, 2).shape[0], 1))], axis=1)
            uv, _ = cv2.projectPoints(np.nan_to_num(flat), np.zeros(3), np.zeros(3), self.matrix, np.asarray(self.dist))
            out = uv.reshape(xy.shape)
            return np.where(np.isfinite(xy), out, np.nan)
        return np.stack([self.fx * xy[..., 0] + self.cx, self.fy * xy[..., 1] + self.cy], axis=-1)

    def to_dict(self) -> dict[str, Any]:
        return {"image_size": [self.width, self.height], "camera_matrix": self.matrix.tolist(),
                "dist_coeffs": list(self.dist)}

    @classmethod
    def from_dict(cls, data: Any, where: str = "intrinsics") -> Intrinsics:
        if not isinstance(data, dict):
            raise CameraConfigError(f"{where}: expected a JSON object, got {type(data).__name__}")
        for key in ("image_size", "camera_matrix"):
            if key not in data:
                raise CameraConfigError(f"{where}: missing field '{key}' (expected image_size [w, h], camera_matrix "
                                        "3x3, dist_coeffs list)")
        size = data["image_size"]
        if not (isinstance(size, list) and len(size) == 2 and all(isinstance(v, int) for v in size)):
            raise CameraConfigError(f"{where}: image_size must be [width, height] in integer pixels, got {size!r}")
        try:
            k = np.asarray(data["camera_matrix"], dtype=np.float64)
        except (TypeError, ValueError):
            k = np.zeros(0)
        if k.shape != (3, 3) or abs(k[0, 1]) > 1e-9 or np.any(k[2] != (0.0, 0.0, 1.0)) or k[1, 0] != 0:
            raise CameraConfigError(f"{where}: camera_matrix must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "
                                    f"got {data['camera_matrix']!r}")
        dist = data.get("dist_coeffs", [])
        if not isinstance(dist, list):
            raise CameraConfigError(f"{where}: dist_coeffs must be a list of numbers, got {dist!r}")
        try:
            return cls(size[0], size[1], k[0, 0], k[1, 1], k[0, 2], k[1, 2], tuple(dist))
        except CameraConfigError as e:
            raise CameraConfigError(f"{where}: {e}") from None


@dataclass(frozen=True)
class Extrinsics:
    """The camera's pose in the trunk frame, and the trunk's height above the floor.

    `rotation` maps camera-frame (OpenCV) vectors to the trunk frame; `position` is the optical centre in the trunk
    frame (m). `from_angles` builds it from a tilt: pitch > 0 looks down.
    """

    position: tuple[float, float, float]
    rotation: np.ndarray = field(repr=False)
    trunk_height: float

    def __post_init__(self) -> None:
        where = "camera extrinsics"
        pos = tuple(_finite("position", v, where) for v in np.asarray(self.position, dtype=object).reshape(-1))
        if len(pos) != 3:
            raise CameraConfigError(f"{where}: position must be 3 numbers (m, trunk frame), got {self.position!r}")
        object.__setattr__(self, "position", pos)
        rot = np.asarray(self.rotation, dtype=np.float64)
        if rot.shape != (3, 3) or not np.all(np.isfinite(rot)) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) \
                or np.linalg.det(rot) < 0:
            raise CameraConfigError(f"{where}: rotation must be a proper 3x3 rotation matrix, got {self.rotation!r}")
        rot = rot.copy()
        rot.setflags(write=False)
        object.__setattr__(self, "rotation", rot)
        h = _finite("trunk_height", self.trunk_height, where)
        if h <= 0:
            raise CameraConfigError(f"{where}: trunk_height must be > 0 m, got {self.trunk_height!r}")
        object.__setattr__(self, "trunk_height", h)
        if h + pos[2] <= 0:
            raise CameraConfigError(f"{where}: the camera would be below the floor (trunk_height + z = {h + pos[2]})")

    @classmethod
    def from_angles(cls, position: tuple[float, float, float], pitch_deg: float, *, yaw_deg: float = 0.0,
                    roll_deg: float = 0.0, trunk_height: float) -> Extrinsics:
        """Camera at `position` (trunk frame), turned by yaw (left > 0), then tilted down by pitch, then rolled."""
        vals = [_finite(n, v, "camera extrinsics") for n, v in
                (("pitch_deg", pitch_deg), ("yaw_deg", yaw_deg), ("roll_deg", roll_deg))]
        p, y, r = (math.radians(v) for v in vals)
        return cls(position, _rz(y) @ _ry(p) @ _rx(r) @ _R0, trunk_height)

    def angles_deg(self) -> tuple[float, float, float]:
        """(pitch, yaw, roll) in degrees such that `from_angles` rebuilds this rotation."""
        m = self.rotation @ _R0.T
        pitch = math.asin(max(-1.0, min(1.0, -m[2, 0])))
        yaw = math.atan2(m[1, 0], m[0, 0])
        roll = math.atan2(m[2, 1], m[2, 2])
        return math.degrees(pitch), math.degrees(yaw), math.degrees(roll)

    def to_dict(self) -> dict[str, Any]:
        pitch, yaw, roll = self.angles_deg()
        return {"position_trunk_m": list(self.position), "pitch_down_deg": pitch, "yaw_deg": yaw, "roll_deg": roll,
                "trunk_height_m": self.trunk_height}

    @classmethod
    def from_dict(cls, data: Any, where: str = "extrinsics") -> Extrinsics:
        if not isinstance(data, dict):
            raise CameraConfigError(f"{where}: expected a JSON object, got {type(data).__name__}")
        missing = [k for k in ("position_trunk_m", "pitch_down_deg", "trunk_height_m") if k not in data]
        if missing:
            raise CameraConfigError(f"{where}: missing field(s) {missing} (expected position_trunk_m [x, y, z], "
                                    "pitch_down_deg, trunk_height_m, optional yaw_deg, roll_deg)")
        unknown = sorted(set(data) - {"position_trunk_m", "pitch_down_deg", "yaw_deg", "roll_deg", "trunk_height_m"})
        if unknown:
            raise CameraConfigError(f"{where}: unknown field(s) {unknown}")
        pos = data["position_trunk_m"]
        if not (isinstance(pos, list) and len(pos) == 3):
            raise CameraConfigError(f"{where}: position_trunk_m must be [x, y, z] in metres, got {pos!r}")
        try:
            return cls.from_angles(tuple(pos), data["pitch_down_deg"], yaw_deg=data.get("yaw_deg", 0.0),
                                   roll_deg=data.get("roll_deg", 0.0), trunk_height=data["trunk_height_m"])
        except CameraConfigError as e:
            raise CameraConfigError(f"{where}: {e}") from None


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics and extrinsics together: the map between pixels and the robot's ego ground frame."""

    intrinsics: Intrinsics
    extrinsics: Extrinsics

    def pose_ego(self, trunk_roll: float = 0.0, trunk_pitch: float = 0.0,
                 trunk_height: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(R, t): camera-to-ego rotation and the optical centre in the ego frame, for a trunk attitude."""
        ex = self.extrinsics
        h = ex.trunk_height if trunk_height is None else trunk_height
        r_trunk = _ry(trunk_pitch) @ _rx(trunk_roll)
        return r_trunk @ ex.rotation, np.array([0.0, 0.0, h]) + r_trunk @ np.asarray(ex.position)

    def ground_points(self, uv: np.ndarray, plane_z: float | np.ndarray = 0.0, **attitude: float) -> np.ndarray:
        """Ego (x, y) where the rays through pixels uv (..., 2) meet the plane z = plane_z; NaN where they do not
        (the ray points at or above the horizon of that plane)."""
        r, t = self.pose_ego(**attitude)
        d = self.intrinsics.rays(uv) @ r.T
        dz = d[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (np.asarray(plane_z, dtype=np.float64) - t[2]) / dz
        s = np.where(s > 0, s, np.nan)
        return t[:2] + s[..., None] * d[..., :2]

    def project_ego(self, pts_ego: np.ndarray, **attitude: float) -> np.ndarray:
        """Pixels (..., 2) of ego-frame points (..., 3); NaN behind the camera."""
        r, t = self.pose_ego(**attitude)
        return self.intrinsics.project((np.asarray(pts_ego, dtype=np.float64) - t) @ r)

    def to_dict(self) -> dict[str, Any]:
        return {"intrinsics": self.intrinsics.to_dict(), "extrinsics": self.extrinsics.to_dict()}

    def save(self, path: str | Path) -> None:
        atomic.write_json(path, self.to_dict(), sort_keys=False)


def read_json(path: str | Path, what: str) -> dict[str, Any]:
    """A JSON object from `path`, with errors that name the file."""
    path = Path(path)
    if not path.is_file():
        raise CameraConfigError(f"{what} file not found: {path}")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CameraConfigError(f"{what} file {path}: not readable JSON ({e})") from None
    if not isinstance(data, dict):
        raise CameraConfigError(f"{what} file {path}: expected a JSON object, got {type(data).__name__}")
    return data


def radial_factor(dist: tuple[float, ...], r: float) -> float:
    """OpenCV's radial distortion factor 1 + k1 r^2 + k2 r^4 + k3 r^6 at undistorted radius r = tan(angle)."""
    k = (tuple(dist) + (0.0,) * 5)[:5]
    r2 = r * r
    return 1.0 + k[0] * r2 + k[1] * r2 * r2 + k[4] * r2 * r2 * r2


def check_monotonic(dist: tuple[float, ...], max_angle_deg: float, where: str) -> None:
    """A lens model whose image radius stops growing before `max_angle_deg` folds rays onto one pixel: reject it."""
    r = np.tan(np.radians(np.linspace(0.0, max_angle_deg, 200)))
    rd = r * np.array([radial_factor(dist, float(x)) for x in r])
    if np.any(np.diff(rd) <= 0):
        raise CameraConfigError(f"{where}: distortion {tuple(dist)} is not monotonic up to {max_angle_deg:.0f} deg "
                                "off axis (the image would fold)")


# -- the camera in a MuJoCo model --------------------------------------------------------------------------------
def from_mujoco(model: Any, camera: str = "head_cam", *, width: int = 320, height: int = 240,
                fovy_deg: float | None = None, trunk: str = "trunk", keyframe: str = "home") -> CameraModel:
    """The camera `camera` of a MuJoCo model (an `mujoco.MjModel`) as a CameraModel.

    Extrinsics are the camera's pose relative to body `trunk` in keyframe `keyframe` (the standing pose), and the
    trunk's height above z = 0 there. `fovy_deg` overrides the model's vertical field of view (sim.py renders it).
    The lens's radial distortion is the model's custom numeric `<camera>_dist` (OpenCV's k1, k2, p1, p2[, k3]), if
    there is one; MuJoCo itself renders pinhole images, which sim.py warps into the distorted one.
    """
    import mujoco

    try:
        cam_id = model.camera(camera).id
    except KeyError:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise CameraConfigError(f"camera {camera!r} not found in the model; it has {names}") from None
    try:
        trunk_id = model.body(trunk).id
    except KeyError:
        raise CameraConfigError(f"body {trunk!r} (the camera's extrinsics refer to it) not in the model") from None
    if fovy_deg is None:
        if np.any(model.cam_sensorsize[cam_id] > 0):
            raise CameraConfigError(f"camera {camera!r} uses sensorsize/focal intrinsics; pass fovy_deg explicitly")
        fovy_deg = float(model.cam_fovy[cam_id])
    dist = lens_distortion(model, camera)
    intr = Intrinsics.from_fovy(width, height, fovy_deg, dist)
    if dist:
        check_monotonic(dist, min(89.0, intr.max_ray_angle_deg() + 1.0), f"camera {camera!r}")
    data = mujoco.MjData(model)
    try:
        key = model.key(keyframe).id
        mujoco.mj_resetDataKeyframe(model, data, key)
    except KeyError:
        raise CameraConfigError(f"keyframe {keyframe!r} (the standing pose) not in the model") from None
    mujoco.mj_forward(model, data)  # camera poses come from mj_camlight, after the kinematics
    r_wt = data.xmat[trunk_id].reshape(3, 3)
    p_wt = data.xpos[trunk_id]
    r_wc = data.cam_xmat[cam_id].reshape(3, 3) @ _MJ_TO_CV
    p_wc = data.cam_xpos[cam_id]
    ex = Extrinsics(tuple(r_wt.T @ (p_wc - p_wt)), r_wt.T @ r_wc, float(p_wt[2]))
    return CameraModel(intr, ex)


def lens_distortion(model: Any, camera: str) -> tuple[float, ...]:
    """The custom numeric `<camera>_dist` of a MuJoCo model, or () for a pinhole camera."""
    try:
        num = model.numeric(f"{camera}_dist")
    except KeyError:
        return ()
    return tuple(float(v) for v in num.data)


class Upright:
    """A level virtual camera at the real one's optical centre, looking along its heading, and the map from the real
    image into it: in the virtual image every vertical line of the world is a column (a tilted camera sees posts lean
    towards the point below it), and lens distortion is gone.

    `max_depression_deg` / `max_azimuth_deg` bound the virtual image, whose size grows with the tangent of both (and
    so does the cost of warping into it). A post's foot nearer than the 0.3 m the detector trusts is below 50 deg of
    depression from the head camera.
    """

    def __init__(self, cam: CameraModel, *, max_depression_deg: float = 55.0, max_azimuth_deg: float = 65.0,
                 focal_scale: float | None = None, **attitude: float) -> None:
        import cv2

        intr = cam.intrinsics
        r_c, self.origin = cam.pose_ego(**attitude)
        axis = r_c[:, 2]
        self.r_v = _rz(math.atan2(axis[1], axis[0])) @ _R0  # virtual camera -> ego
        self.r_rect = self.r_v.T @ r_c  # real camera -> virtual camera
        # A level pinhole view of a tilted wide lens stretches the horizon band, where the far posts' feet are; at the
        # lens's centre focal length a virtual row there would span more than a real pixel (about 20 cm at 3 m).
        if focal_scale is None:
            focal_scale = 1.5 if any(intr.dist) else 1.0
        f = intr.fy * focal_scale
        w, h = intr.width, intr.height
        n = 33
        us, vs = np.linspace(0, w - 1, n), np.linspace(0, h - 1, n)
        border = np.concatenate([np.stack([us, np.zeros(n)], 1), np.stack([us, np.full(n, h - 1)], 1),
                                 np.stack([np.zeros(n), vs], 1), np.stack([np.full(n, w - 1), vs], 1)])
        rays = intr.rays(border) @ self.r_rect.T
        rays = rays[rays[:, 2] > 1e-6]
        if len(rays) == 0:
            raise CameraConfigError("upright view: the camera looks straight up or down; no level view exists")
        u = np.clip(f * rays[:, 0] / rays[:, 2], -f * math.tan(math.radians(max_azimuth_deg)),
                    f * math.tan(math.radians(max_azimuth_deg)))
        v = np.clip(f * rays[:, 1] / rays[:, 2], -f * math.tan(math.radians(max_depression_deg)),
                    f * math.tan(math.radians(max_depression_deg)))
        u0, v0 = math.floor(u.min()), math.floor(v.min())
        self.size = (int(math.ceil(u.max())) - u0 + 1, int(math.ceil(v.max())) - v0 + 1)  # (width, height)
        self.k_v = np.array([[f, 0.0, -u0], [0.0, f, -v0], [0.0, 0.0, 1.0]])
        self.map1, self.map2 = cv2.initUndistortRectifyMap(intr.matrix, np.asarray(intr.dist) if intr.dist else None,
                                                           self.r_rect, self.k_v, self.size, cv2.CV_16SC2)
        self.intrinsics = intr
        # Where the real image lands in the virtual one (False outside it).
        self.footprint = self.warp(np.full((h, w), 255, np.uint8)) > 127

    def warp(self, img: np.ndarray) -> np.ndarray:
        import cv2

        return cv2.remap(img, self.map1, self.map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def rays_virtual(self, uv_v: np.ndarray) -> np.ndarray:
        uv_v = np.asarray(uv_v, dtype=np.float64)
        x = (uv_v[..., 0] - self.k_v[0, 2]) / self.k_v[0, 0]
        y = (uv_v[..., 1] - self.k_v[1, 2]) / self.k_v[1, 1]
        return np.stack([x, y, np.ones_like(x)], axis=-1)

    def to_image(self, uv_v: np.ndarray) -> np.ndarray:
        """Real-image pixels of virtual-image pixels."""
        return self.intrinsics.project(self.rays_virtual(uv_v) @ self.r_rect)

    def from_image(self, uv: np.ndarray) -> np.ndarray:
        """Virtual-image pixels of real-image pixels (NaN for rays behind the virtual camera)."""
        v = self.intrinsics.rays(uv) @ self.r_rect.T
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(v[..., 2] > 0, v[..., 2], np.nan)
        return (v[..., :2] / z[..., None]) * np.diag(self.k_v)[:2] + self.k_v[:2, 2]
