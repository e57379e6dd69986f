"""Field lines and the centre circle: white carpet markings as pose fixes for the world model.

Detection (`line_points`): the white pixels of a head-camera frame (HSV: low saturation, high value), sampled on a
coarse grid, are projected onto the carpet through the camera model (its distortion included); only points between
`min_range` and `max_range` are kept, which drops the robot's own light-grey parts (at the feet) and far points whose
ground position a pixel's quantisation blurs.

Matching (`FieldLines.residuals`): each ground point is put into the field frame with the pose belief and matched to
the nearest marking of the map (tasks.field.FieldParams): the four boundary lines, the halfway line and the centre
circle. Its residual is the signed distance to that marking's centre line (a point-to-line or point-to-circle
residual), with its Jacobian with respect to the pose; points farther than a gate from every marking are dropped (a
net, a white thing off the field, a point matched through a wrong pose). Everything is vectorised over the points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from tasks.field import FieldParams

if TYPE_CHECKING:
    from tasks.perception.camera import CameraModel


@dataclass(frozen=True)
class LineConfig:
    """White-marking detection and matching (pixels, m). Defaults fit the simulation's flat white lines."""

    s_max: int = 45  # HSV saturation at most ... (white)
    v_min: int = 200  # ... and value at least (the robot's 0.8-grey parts and the 0.9-grey nets are darker lit)
    step: int = 4  # px: sample the mask every `step` pixels in both directions
    min_range: float = 0.25  # m: nearer ground points are the robot's own feet and arms
    max_range: float = 2.5  # m: farther ones are blurred by a pixel's footprint
    max_points: int = 40  # the points one frame contributes (an even subsample): they are not independent


def line_points(frame: np.ndarray, cam: CameraModel, cfg: LineConfig = LineConfig(), **attitude: float) -> np.ndarray:
    """Ego ground points (n, 2) of the white markings seen in an RGB frame (n may be 0)."""
    import cv2  # detection only: the world model uses this module's map without OpenCV

    from tasks.perception.detect import check_frame, check_frame_size

    frame = check_frame(frame, "line_points")
    check_frame_size(frame.shape[1], frame.shape[0], cam.intrinsics, "line_points: the frame")
    sub = frame[cfg.step // 2::cfg.step, cfg.step // 2::cfg.step]
    hsv = cv2.cvtColor(np.ascontiguousarray(sub), cv2.COLOR_RGB2HSV)
    mask = (hsv[..., 1] <= cfg.s_max) & (hsv[..., 2] >= cfg.v_min)
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        return np.zeros((0, 2))
    uv = np.stack([cols * cfg.step + cfg.step // 2, rows * cfg.step + cfg.step // 2], axis=-1).astype(np.float64)
    pts = cam.ground_points(uv, 0.0, **attitude)
    rng = np.hypot(pts[:, 0], pts[:, 1])
    keep = np.isfinite(rng) & (rng >= cfg.min_range) & (rng <= cfg.max_range)
    pts = pts[keep]
    if len(pts) > cfg.max_points:
        pts = pts[np.linspace(0, len(pts) - 1, cfg.max_points).round().astype(int)]
    return pts


class FieldLines:
    """The field's markings as a map: straight lines (segments) and the centre circle."""

    def __init__(self, field: FieldParams | None = None) -> None:
        f = field or FieldParams()
        hl, hw = f.half_length, f.half_width
        # Segments (a, b): the centre lines of the boundary lines and of the halfway line.
        self.a = np.array([[-hl, hw], [-hl, -hw], [hl, -hw], [-hl, -hw], [0.0, -hw]])
        self.b = np.array([[hl, hw], [hl, -hw], [hl, hw], [-hl, hw], [0.0, hw]])
        self.radius = f.centre_circle_radius
        self.line_width = f.line_width

    def residuals(self, pose: np.ndarray, pts_ego: np.ndarray, gate: float,
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(residuals (m,), Jacobian (m, 3) with respect to the pose, indices (m,) into `pts_ego`) of the ego points
        matched within `gate` m of a marking, for a pose (x, y, heading)."""
        x, y, th = (float(v) for v in pose)
        c, s = math.cos(th), math.sin(th)
        rot = np.array([[c, -s], [s, c]])
        w = pts_ego @ rot.T + np.array([x, y])  # field frame
        # d(world)/d(heading) for each point: the ego point turned by 90 degrees more.
        dw_dth = pts_ego @ np.array([[-s, c], [-c, -s]])
        # Straight lines: the nearest point on each segment.
        ab = self.b - self.a  # (L, 2)
        t = np.clip(np.einsum("nlk,lk->nl", w[:, None, :] - self.a[None], ab) / np.einsum("lk,lk->l", ab, ab),
                    0.0, 1.0)
        near = self.a[None] + t[..., None] * ab[None]  # (n, L, 2)
        diff = w[:, None, :] - near
        dist = np.hypot(diff[..., 0], diff[..., 1])  # (n, L)
        # The circle.
        rc = np.hypot(w[:, 0], w[:, 1])
        dcirc = np.abs(rc - self.radius)
        all_d = np.concatenate([dist, dcirc[:, None]], axis=1)
        best = np.argmin(all_d, axis=1)
        d = all_d[np.arange(len(w)), best]
        ok = d <= gate
        if not np.any(ok):
            return np.zeros(0), np.zeros((0, 3)), np.zeros(0, dtype=int)
        w, dw_dth, best, diff = w[ok], dw_dth[ok], best[ok], diff[ok]
        n_lines = len(self.a)
        is_line = best < n_lines
        # The unit normal from the marking to the point: the residual is the distance along it.
        normal = np.empty_like(w)
        resid = np.empty(len(w))
        li = np.where(is_line, best, 0)
        dl = diff[np.arange(len(w)), li]
        seg_n = np.stack([-ab[:, 1], ab[:, 0]], axis=1) / np.hypot(ab[:, 0], ab[:, 1])[:, None]
        normal[is_line] = seg_n[li[is_line]]
        resid[is_line] = np.einsum("nk,nk->n", dl[is_line], normal[is_line])
        circ = ~is_line
        if np.any(circ):
            r = np.hypot(w[circ, 0], w[circ, 1])
            normal[circ] = w[circ] / np.maximum(r, 1e-9)[:, None]
            resid[circ] = r - self.radius
        jac = np.concatenate([normal, np.einsum("nk,nk->n", normal, dw_dth)[:, None]], axis=1)
        return resid, jac, np.flatnonzero(ok)
