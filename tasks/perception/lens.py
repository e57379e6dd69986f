"""A distorted (wide-angle) camera image from a pinhole render: MuJoCo renders pinhole views only.

The pinhole view is rendered wide enough to hold every ray of the distorted image (its corners reach furthest off
axis), at `render_scale` times the output's size. At 1 (the default) the output's centre, where a barrel lens
magnifies most, is upsampled about 1.5x; 1.25 brings that to 1.2x for 1.4x the rendering time, and did not change
the scoring test's outcomes in camera mode (10/10 either way). `warp` then looks each output pixel's ray up in the
pinhole render with OpenCV's `remap`.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from tasks.perception.camera import Intrinsics


def set_fovy(scene, fovy_deg: float) -> None:
    """Give every GL camera of an updated `mujoco.MjvScene` the vertical field of view `fovy_deg`.

    The GL camera's frustum, not the model, carries the field of view, so the model stays untouched (a wide pinhole
    render for `LensWarp` is made this way).
    """
    for cam in scene.camera:
        half = cam.frustum_near * math.tan(math.radians(0.5 * fovy_deg))
        cam.frustum_top, cam.frustum_bottom = half, -half


class LensWarp:
    """Maps a pinhole render (`render_size`, vertical field of view `render_fovy_deg`) onto `intrinsics`' image."""

    def __init__(self, intrinsics: Intrinsics, render_scale: float = 1.0) -> None:
        w, h = intrinsics.width, intrinsics.height
        self.intrinsics = intrinsics
        self.render_size = (round(w * render_scale), round(h * render_scale))  # (width, height)
        wr, hr = self.render_size
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        rays = intrinsics.rays(np.stack([u, v], axis=-1))
        # The largest square-pixel focal length that still fits every ray (with half a pixel to spare) in the render.
        f = min((0.5 * wr - 1.0) / np.abs(rays[..., 0]).max(), (0.5 * hr - 1.0) / np.abs(rays[..., 1]).max())
        self.render_focal = float(f)
        self.render_fovy_deg = math.degrees(2.0 * math.atan(0.5 * hr / f))
        self.map_x = (f * rays[..., 0] + 0.5 * (wr - 1)).astype(np.float32)
        self.map_y = (f * rays[..., 1] + 0.5 * (hr - 1)).astype(np.float32)

    def warp(self, render: np.ndarray, nearest: bool = False) -> np.ndarray:
        """The distorted image of a pinhole render (H_r x W_r [x C]); `nearest` for label images (segmentation)."""
        interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
        return cv2.remap(render, self.map_x, self.map_y, interp, borderMode=cv2.BORDER_REPLICATE)
