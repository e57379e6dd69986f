"""The emulator's cameras: the simulated robot's head camera, and an overhead camera with the tracker's markers.

The overhead camera looks straight down from `camera_height_m` above the centre spot, a pinhole whose field of view
just covers the field and the goals' depth (`half_width_m` either side of the centre; a frame wider than 4:3 gets a
wider lens, so that it covers at least what the 4:3 one does across the field): a high camera with a narrow lens, as
small-size leagues mount it, keeps the parallax of the robot's head small. MuJoCo renders the
scene at `render_scale` of the stream's size (software rendering is slow; the ball and robot stay several pixels
across), the frame is scaled up, and the ArUco markers are drawn in at full resolution where the camera sees them:
the four corner markers flat on the floor, and the robot's marker on top of its head, posed with the head (a falling
robot tilts it; the plate reaches `marker_offset_m` behind the head, by default as `tracker.marker_offset_for` places a
marker of that size). Markers cover what lies under them, as the
paper ones do. `overhead_blur_px` blurs the overhead frame by a Gaussian of that many pixels, for a webcam's soft lens
(an assumption per camera; 0, sharp, by default).
"""

from __future__ import annotations

import math
import threading
from typing import Any

import cv2
import numpy as np

from tasks.field import FieldParams
from tasks.hardware import markers
from tasks.hardware.tracker import MARKER_SIZE_M, marker_offset_for

HEAD_BODY, HEAD_GEOM, HEAD_CAMERA = "head", "head_vis", "head_cam"
# The overhead view's ground, half-extents (m): the field and the goals' depth along x; along y the side lines and a
# margin, as far as a 4:3 frame of that width reaches (training situations put the robot as far out as y = +-2 m).
COVER_X_M, COVER_Y_M = 2.9, 2.9 * 3 / 4


class SimCameras:
    """Renders `frames(physics)` -> {"overhead": BGR, "head": BGR} (the `views` asked for; module docstring)."""

    def __init__(self, *, overhead_size: tuple[int, int] = (1600, 1200), render_scale: float = 0.4,
                 camera_height_m: float = 10.0, half_width_m: float | None = None,
                 head_size: tuple[int, int] = (320, 240),
                 marker_size_m: float = MARKER_SIZE_M, marker_offset_m: float | None = None,
                 corner_size_m: float = markers.CORNER_MARKER_SIZE_M,
                 field: FieldParams | None = None, views: tuple[str, ...] = ("overhead", "head"),
                 overhead_blur_px: float = 0.0) -> None:
        unknown = sorted(set(views) - {"overhead", "head"})
        if unknown:
            raise ValueError(f"views: expected some of ['head', 'overhead'], got {unknown}")
        self.views = tuple(views)
        if not 0 < render_scale <= 1:
            raise ValueError(f"render_scale: expected a number in (0, 1], got {render_scale!r}")
        if not 0 <= overhead_blur_px < 10:
            raise ValueError(f"overhead_blur_px: expected a Gaussian sigma in [0, 10) pixels, got {overhead_blur_px!r}")
        self.overhead_blur_px = overhead_blur_px
        self.overhead_size, self.render_scale, self.camera_height_m = overhead_size, render_scale, camera_height_m
        aspect = overhead_size[0] / overhead_size[1]
        if half_width_m is None:
            half_width_m = max(COVER_X_M, COVER_Y_M * aspect)
        self.fovy_deg = math.degrees(2 * math.atan(half_width_m / aspect / camera_height_m))
        self.head_size, self.marker_size_m, self.corner_size_m = head_size, marker_size_m, corner_size_m
        self.marker_offset_m = marker_offset_for(marker_size_m) if marker_offset_m is None else marker_offset_m
        self.field = field or FieldParams()
        # (id(model), view) -> (model, renderer). An EGL context is current in the thread that made it: the emulator
        # renders, and closes, in the thread that serves its bridge.
        self._renderers: dict[tuple[int, str], tuple[Any, Any]] = {}
        self._thread: int | None = None
        self._head_lens: Any = None  # LensWarp of the head camera's lens, False for a pinhole one; made at first use

    @property
    def camera_xyz(self) -> tuple[float, float, float]:
        return (0.0, 0.0, self.camera_height_m)

    def head_calibration(self, physics: Any) -> dict[str, Any]:
        """The head camera's intrinsics, exact (the model's lens at `head_size`), as the JSON `tasks.perception.real
        calibrate` writes of a real one: the file `camera:URL?calib=FILE` reads."""
        from tasks.perception.camera import from_mujoco

        width, height = self.head_size
        return from_mujoco(physics.model.ptr, HEAD_CAMERA, width=width, height=height).intrinsics.to_dict()

    def _renderer(self, name: str, model: Any, width: int, height: int) -> Any:
        from tasks import gl

        key = (id(model), name)  # one context per task's model (the emulator keeps one environment per task)
        if self._thread is None:
            self._thread = threading.get_ident()
        elif self._thread != threading.get_ident():
            raise RuntimeError("SimCameras: render from the thread that rendered first (EGL contexts are per thread)")
        if key not in self._renderers:
            # Free cameras take the model's global fovy; the robot's own cameras keep theirs.
            model.vis.global_.fovy = self.fovy_deg
            model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
            model.vis.global_.offheight = max(model.vis.global_.offheight, height)
            self._renderers[key] = (model, gl.renderer(model, height=height, width=width))
        return self._renderers[key][1]

    def head_top(self, physics: Any) -> tuple[np.ndarray, np.ndarray]:
        """The centre of the head's top face (world, m) and the head's rotation matrix."""
        xpos = physics.named.data.xpos[HEAD_BODY]
        rot = physics.named.data.xmat[HEAD_BODY].reshape(3, 3)
        top = float(physics.named.model.geom_size[HEAD_GEOM][2]) + 0.001
        return xpos + rot @ np.array([0.0, 0.0, top]), rot

    def _project(self, points: np.ndarray, eye: np.ndarray, forward: np.ndarray, up: np.ndarray, fovy_deg: float,
                 width: int, height: int) -> np.ndarray:
        right = np.cross(forward, up)
        d = np.atleast_2d(points) - eye
        depth = d @ forward
        f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2)
        return np.stack([0.5 * width + f * (d @ right) / depth, 0.5 * height - f * (d @ up) / depth], axis=1)

    def overhead(self, physics: Any) -> np.ndarray:
        import mujoco

        model, data = physics.model.ptr, physics.data.ptr
        w, h = self.overhead_size
        rw, rh = max(1, round(w * self.render_scale)), max(1, round(h * self.render_scale))
        renderer = self._renderer("overhead", model, rw, rh)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = (0.0, 0.0, 0.0)
        cam.distance, cam.elevation, cam.azimuth = self.camera_height_m, -90.0, 90.0
        renderer.update_scene(data, camera=cam)
        rgb = renderer.render()
        # The rendered view is the average of the scene's two eye cameras (mono rendering).
        eyes = renderer.scene.camera
        eye = 0.5 * (np.array(eyes[0].pos) + np.array(eyes[1].pos))
        forward = np.array(eyes[0].forward, float)
        up = np.array(eyes[0].up, float)
        frame = cv2.resize(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), (w, h), interpolation=cv2.INTER_LINEAR)
        fovy = self.fovy_deg

        def px(points: np.ndarray) -> np.ndarray:
            return self._project(points, eye, forward, up, fovy, w, h)

        for marker_id, xy in markers.corner_positions(self.field).items():
            sq = markers.square_corners(xy, 0.0, self.corner_size_m)
            markers.paste_marker(frame, marker_id, px(np.column_stack([sq, np.full(4, 0.001)])))
        top, rot = self.head_top(physics)
        s = 0.5 * self.marker_size_m
        local = np.array([[s, s, 0.0], [s, -s, 0.0], [-s, -s, 0.0], [-s, s, 0.0]])  # TL TR BR BL, top edge forward
        local[:, 0] += self.marker_offset_m  # on its plate behind the head
        corners = top + local @ rot.T
        if np.all((corners - eye) @ forward > 0.05):
            markers.paste_marker(frame, markers.ROBOT_MARKER_ID, px(corners))
        if self.overhead_blur_px > 0:  # a webcam's soft lens and focus (the markers are drawn sharp)
            frame = cv2.GaussianBlur(frame, (0, 0), self.overhead_blur_px)
        return frame

    def head(self, physics: Any) -> np.ndarray:
        model, data = physics.model.ptr, physics.data.ptr
        w, h = self.head_size
        if self._head_lens is None:  # the robot's lens, as tasks.perception renders it (a wide pinhole, warped)
            from tasks.perception.camera import from_mujoco
            from tasks.perception.lens import LensWarp

            intr = from_mujoco(model, HEAD_CAMERA, width=w, height=h).intrinsics
            self._head_lens = LensWarp(intr) if any(intr.dist) else False
        lens = self._head_lens
        rw, rh = lens.render_size if lens else (w, h)
        renderer = self._renderer("head", model, rw, rh)
        renderer.update_scene(data, camera=HEAD_CAMERA)
        if lens:
            from tasks.perception.lens import set_fovy

            set_fovy(renderer.scene, lens.render_fovy_deg)
            return cv2.cvtColor(lens.warp(renderer.render()), cv2.COLOR_RGB2BGR)
        return cv2.cvtColor(renderer.render(), cv2.COLOR_RGB2BGR)

    def frames(self, physics: Any) -> dict[str, np.ndarray]:
        return {name: getattr(self, name)(physics) for name in self.views}

    def close(self) -> None:
        """Free the rendering contexts; call it from the rendering thread (elsewhere it leaves them to the process)."""
        if self._thread not in (None, threading.get_ident()):
            return
        for _, r in self._renderers.values():
            r.close()
        self._renderers, self._thread = {}, None
