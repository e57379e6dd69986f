"""Colour segmentation and blob analysis: the orange ball and both goals' posts (yellow and blue) in one RGB frame.

Ball: the pixels in the ball's HSV range, grouped into 8-connected blobs; the roundest sizeable blob wins. Its centre
and radius come from the blob's moments, or, where the blob is cut by the image border, from a circle fitted to its
contour away from the border. A blob that stands on a goal's colour is no ball: a ball lies on the carpet, so what is
seen just below it is the nearer carpet (a post in front of it would hide its lower part, not lie under it); orange
on a post is the post's own shading, or JPEG's fringe where a yellow post meets the dark net or background (the
yellow's chroma, shared over a 2 x 2 pixel block with dark pixels, decodes as dark orange, and a blob of one such block
is as round as a far ball).

Posts: the pixels in a goal's HSV range (the opponent goal's yellow, the own goal's blue: the same detector for both),
opened with a vertical line so that only vertical structures taller than `post_min_height` survive (the crossbar, thin
fringes around the ball and noise go). Each blob's columns are split where the blob's lowest row jumps (a crossbar that
survives the opening joins the posts into one blob; the posts reach lower than it), and each part that is taller than
it is wide is a post, measured at its bottom: where it meets the carpet. In a level view, each post also carries how
high its blob's top stands above the carpet (`top_height`), which tasks/perception/ego.py checks against the goal's
height.

All coordinates are pixels with (0, 0) the centre of the top-left pixel (tasks/perception/camera.py).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from tasks.perception.camera import Upright


class FrameError(ValueError):
    """A frame that is not an RGB image."""


@dataclass(frozen=True)
class ColorRange:
    """An HSV box in OpenCV units: hue 0-179 (wraps when h_lo > h_hi), saturation and value 0-255."""

    h_lo: int
    h_hi: int
    s_min: int
    v_min: int
    s_max: int = 255
    v_max: int = 255

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            top = 179 if f.name.startswith("h") else 255
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 0 <= v <= top:
                raise ValueError(f"ColorRange.{f.name} must be an integer in [0, {top}], got {v!r}")
        if self.s_min > self.s_max or self.v_min > self.v_max:
            raise ValueError(f"ColorRange: empty saturation or value range in {self}")

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        lo = (self.s_min, self.v_min)
        hi = (self.s_max, self.v_max)
        if self.h_lo <= self.h_hi:
            return cv2.inRange(hsv, (self.h_lo, *lo), (self.h_hi, *hi))
        return cv2.inRange(hsv, (self.h_lo, *lo), (179, *hi)) | cv2.inRange(hsv, (0, *lo), (self.h_hi, *hi))


_RANGES = ("ball", "goal", "own_goal")  # DetectorConfig's colour ranges


@dataclass(frozen=True)
class DetectorConfig:
    """Colour ranges and blob limits. Defaults fit the simulation's materials (orange ball hue ~14, yellow ~26, blue
    ~112; the carpet's green is 60-89 and the robot's blue visor is behind the lens)."""

    ball: ColorRange = ColorRange(4, 21, 120, 50)
    goal: ColorRange = ColorRange(22, 40, 120, 50)  # the opponent goal (yellow)
    own_goal: ColorRange = ColorRange(100, 125, 120, 50)  # the own goal (blue)
    ball_min_area: int = 4  # px: about 2.2 px across, a ball some 3.5 m away at 320x240 (fx 112 px)
    ball_min_fill: float = 0.45  # blob area / area of the circle fitted to it
    # px: rows skipped under a ball blob before the two rows it stands on are looked at (the module docstring):
    # compression and blur smear the ball's colour over them, and orange blended with green reads as yellow.
    ball_base_gap: int = 2
    post_min_height: int = 6  # px: the vertical opening's length
    post_min_width: int = 2  # px
    post_min_aspect: float = 1.5  # height / width of a post's part
    post_jump: int = 4  # px: a change of the lowest row between neighbouring columns that splits a blob

    def __post_init__(self) -> None:
        for name in _RANGES:
            if not isinstance(getattr(self, name), ColorRange):
                raise ValueError(f"DetectorConfig.{name} must be a ColorRange, got {getattr(self, name)!r}")
        for name in ("ball_min_area", "post_min_height", "post_min_width", "post_jump"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"DetectorConfig.{name} must be an integer >= 1, got {v!r}")
        if isinstance(self.ball_base_gap, bool) or not isinstance(self.ball_base_gap, int | np.integer) \
                or self.ball_base_gap < 0:
            raise ValueError(f"DetectorConfig.ball_base_gap must be an integer >= 0, got {self.ball_base_gap!r}")
        for name in ("ball_min_fill", "post_min_aspect"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"DetectorConfig.{name} must be a positive number, got {v!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Any, where: str = "detector config") -> DetectorConfig:
        if not isinstance(data, dict):
            raise ValueError(f"{where}: expected a JSON object, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{where}: unknown field(s) {unknown}; expected some of {sorted(known)}")
        kw = dict(data)
        try:
            for name in _RANGES:
                if name in kw:
                    if not isinstance(kw[name], dict):
                        raise ValueError(f"{name} must be an object with h_lo, h_hi, s_min, v_min[, s_max, v_max]")
                    kw[name] = ColorRange(**kw[name])
            return cls(**kw)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{where}: {e}") from None


@dataclass(frozen=True)
class BallBlob:
    u: float  # centre, px
    v: float
    radius: float  # px
    area: int  # px
    touches_border: bool
    confidence: float  # 0..1, from the blob's shape and size


@dataclass(frozen=True)
class PostBlob:
    u: float  # column of the post's axis at its foot, px
    v_bottom: float  # the lower edge of the lowest post pixels at the axis (the foot, on the carpet), px
    width: float  # px, at the foot
    height: int  # px
    touches_side: bool  # cut by the left or right border: the axis is uncertain
    foot_visible: bool  # False when the post reaches the bottom border (its foot is below the image)
    confidence: float
    # How high (m) the top of the blob this post is part of stands above the carpet at the post's foot's range, from the
    # level view (the camera's height times the blob's height over the foot's depression below the horizon); NaN where
    # the row above that top is outside the image (the top is cut, not the post's own) or without a level view.
    top_height: float = math.nan


@dataclass(frozen=True)
class Detections:
    ball: BallBlob | None
    posts: tuple[PostBlob, ...]  # the opponent goal's, left to right in the image
    width: int
    height: int
    own_posts: tuple[PostBlob, ...] = ()  # the own goal's, left to right


def check_frame(image: Any, where: str = "frame") -> np.ndarray:
    """`image` as an H x W x 3 uint8 RGB array, or a FrameError that says what is wrong."""
    if image is None:
        raise FrameError(f"{where}: no image (None); the camera returned nothing")
    if not isinstance(image, np.ndarray):
        raise FrameError(f"{where}: expected a numpy array (H x W x 3, uint8 RGB), got {type(image).__name__}")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 8 or image.shape[1] < 8:
        raise FrameError(f"{where}: expected an H x W x 3 RGB image (at least 8 x 8), got shape {image.shape}")
    if image.dtype != np.uint8:
        raise FrameError(f"{where}: expected dtype uint8, got {image.dtype}")
    return image


def check_frame_size(width: int, height: int, intrinsics: Any, where: str = "frame") -> None:
    """FrameError unless a `width` x `height` frame is of the size the camera model (`intrinsics`) was made for: its
    pixels would be read through another image's focal length and centre, and every measurement come out wrong
    without a sign (a 640 x 480 frame through a 320 x 240 model put the ball 0.6 m off and lost a post)."""
    if (width, height) != (intrinsics.width, intrinsics.height):
        raise FrameError(f"{where}: {width} x {height} pixels, but the camera model is {intrinsics.width} x "
                         f"{intrinsics.height}: give frames of the calibrated size, or a calibration of this one")


def _fit_circle(pts: np.ndarray) -> tuple[float, float, float] | None:
    """Least-squares (Kasa) circle through points (N, 2): centre and radius, or None if degenerate."""
    if len(pts) < 5:
        return None
    x, y = pts[:, 0], pts[:, 1]
    a = np.stack([x, y, np.ones_like(x)], axis=1)
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = 0.5 * sol[0], 0.5 * sol[1]
    r2 = sol[2] + cx * cx + cy * cy
    if not np.isfinite(r2) or r2 <= 0:
        return None
    return float(cx), float(cy), float(math.sqrt(r2))


def _on_a_post(goal_mask: np.ndarray, x0: int, bottom: int, width: int, gap: int) -> bool:
    """Whether most of the two rows `gap` rows under a blob (its columns x0.., its lowest row `bottom`) are a goal's
    colour (the module docstring: a ball stands on the carpet). Nothing to look at (the blob reaches the bottom
    border): it cannot be told, and the blob is not refused."""
    band = goal_mask[bottom + 1 + gap:bottom + 3 + gap, x0:x0 + width]
    return band.size > 0 and 2 * cv2.countNonZero(band) >= band.size


def _ball(mask: np.ndarray, cfg: DetectorConfig, goal_mask: np.ndarray | None = None) -> BallBlob | None:
    """The ball's blob in its colour mask; `goal_mask` (both goals' colours) refuses blobs that stand on a post."""
    h, w = mask.shape
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    best: tuple[float, BallBlob] | None = None
    for i in range(1, n):
        x0, y0, bw, bh, area = (int(s) for s in stats[i])
        if area < cfg.ball_min_area:
            continue
        border = x0 == 0 or y0 == 0 or x0 + bw == w or y0 + bh == h
        if not border:
            u, v = float(centroids[i][0]), float(centroids[i][1])
            radius = max(math.sqrt(area / math.pi), 0.5 * max(bw, bh))
            aspect = min(bw, bh) / max(bw, bh)
        else:
            sub = (labels[y0:y0 + bh, x0:x0 + bw] == i).astype(np.uint8)
            contours, _ = cv2.findContours(sub, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float64) + (x0, y0)
            inner = pts[(pts[:, 0] > 0) & (pts[:, 0] < w - 1) & (pts[:, 1] > 0) & (pts[:, 1] < h - 1)]
            fit = _fit_circle(inner)
            if fit is None:
                continue
            u, v, radius = fit
            # The contour runs along pixel centres; the disc's edge lies half a pixel further out.
            radius += 0.5
            aspect = 1.0
        if border:
            # Compare with the part of the fitted circle inside the frame, not the whole circle.
            disc = np.zeros((h, w), np.uint8)
            cv2.circle(disc, (round(u * 16), round(v * 16)), max(1, round(radius * 16)), 1, -1, cv2.LINE_8, 4)
            fill = area / max(1, int(np.count_nonzero(disc)))
        else:
            fill = area / (math.pi * radius * radius)
        if fill < cfg.ball_min_fill or fill > 1.6 or aspect < 0.5:
            continue
        if goal_mask is not None and _on_a_post(goal_mask, x0, y0 + bh - 1, bw, cfg.ball_base_gap):
            continue
        size = min(1.0, area / (math.pi * 3.0 * 3.0))
        conf = min(1.0, fill / 0.8) * min(1.0, aspect / 0.8) * (0.5 + 0.5 * size) * (0.7 if border else 1.0)
        blob = BallBlob(u, v, radius, area, border, float(conf))
        score = conf * area
        if best is None or score > best[0]:
            best = (score, blob)
    return None if best is None else best[1]


_LEAN = math.tan(math.radians(10.0))  # how far a post may lean in the level view (an assumption; see _posts)


def _posts(mask: np.ndarray, cfg: DetectorConfig, upright: Upright | None) -> list[PostBlob]:
    if not cv2.countNonZero(mask):  # no goal colour in view: skip the level view's remap
        return []
    if upright is not None:
        mask = (upright.warp(mask) > 127).astype(np.uint8) * 255
        inside = upright.footprint
    else:
        inside = np.ones(mask.shape, bool)
    h, w = mask.shape
    # An odd length keeps the opening centred: OpenCV does not mirror an even kernel's anchor between its two passes.
    kernel = np.ones((cfg.post_min_height | 1, 1), np.uint8)
    vertical = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(vertical, connectivity=8)
    rows = np.arange(h)[:, None]
    out: list[PostBlob] = []
    for i in range(1, n):
        x0, y0, bw, bh, area = (int(s) for s in stats[i])
        if bh < cfg.post_min_height or bw < cfg.post_min_width:
            continue
        sub = labels[y0:y0 + bh, x0:x0 + bw] == i
        present = sub.any(axis=0)
        bottom = np.where(sub, rows[:bh], -1).max(axis=0) + y0  # lowest row per column
        top = np.where(sub, rows[:bh], bh).min(axis=0) + y0
        # The whole blob's top (a post near the wide lens's side still leans in the level view, so one part's columns
        # need not reach it): where the row above it lies in the image, the top is the post's own, not the border's.
        # The level view is the nominal attitude's, and a post leans in it by the trunk's sway (and, at the wide
        # lens's side, by any error in its model): the row must be in the image that lean's width to either side too.
        top_cols = np.flatnonzero(top == y0)
        lean = math.ceil(_LEAN * bh) + 1
        band = np.arange(max(x0 + top_cols[0] - lean, 0), min(x0 + top_cols[-1] + lean + 1, w))
        blob_top_visible = y0 >= 2 and bool(inside[y0 - 2, band].all())
        # Split the columns where the lowest row jumps (posts below a crossbar) or the blob has a gap.
        cuts = np.flatnonzero((np.abs(np.diff(bottom)) > cfg.post_jump) | ~present[1:] | ~present[:-1]) + 1
        for seg in np.split(np.arange(bw), cuts):
            seg = seg[present[seg]]
            if len(seg) < cfg.post_min_width:
                continue
            seg_bottom, seg_top = bottom[seg], top[seg]
            height = int(seg_bottom.max() - seg_top.min() + 1)
            if height < cfg.post_min_aspect * len(seg) or height < cfg.post_min_height:
                continue
            # The foot: a cylinder's base is lowest on its axis, so use the middle half of the columns.
            q = len(seg) // 4
            mid = seg[q:len(seg) - q]
            u = x0 + 0.5 * (seg[0] + seg[-1])
            v_bottom = float(np.max(bottom[mid])) + 0.5
            c0, c1 = x0 + seg[0], x0 + seg[-1]
            # Cut by the image's side: the column just beside the post lies outside the real image.
            side = c0 == 0 or c1 == w - 1 or not inside[int(seg_bottom.max()), c0 - 1] \
                or not inside[int(seg_bottom.max()), c1 + 1]
            below = int(seg_bottom.max()) + 2
            foot = below < h and bool(inside[below, x0 + mid].all())
            conf = min(1.0, len(seg) / 3.0) * min(1.0, height / (3.0 * cfg.post_min_height)) * (0.6 if side else 1.0)
            top_height = math.nan
            if upright is not None:
                depression = v_bottom - upright.k_v[1, 2]  # rows below the level view's horizon
                if blob_top_visible and depression > 0:
                    top_height = float(upright.origin[2] * (v_bottom - y0 + 0.5) / depression)
                u, v_bottom = (float(c) for c in upright.to_image(np.array([u, v_bottom])))
            out.append(PostBlob(float(u), float(v_bottom), float(len(seg)), height, bool(side), foot, float(conf),
                                top_height))
    out.sort(key=lambda p: p.u)
    return out


def detect(image: Any, config: DetectorConfig | None = None, upright: Upright | None = None) -> Detections:
    """Find the ball and both goals' posts in an RGB frame (H x W x 3, uint8).

    `upright` (the camera's level view, tasks/perception/camera.py) makes tilted posts vertical before they are looked
    for; without it the camera is taken to be level. Post positions are given in the frame's own pixels either way.
    """
    img = check_frame(image)
    cfg = config or DetectorConfig()
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    goal, own_goal = cfg.goal.mask(hsv), cfg.own_goal.mask(hsv)
    ball = _ball(cfg.ball.mask(hsv), cfg, goal | own_goal)
    posts = _posts(goal, cfg, upright)
    own = _posts(own_goal, cfg, upright)
    return Detections(ball, tuple(posts), img.shape[1], img.shape[0], tuple(own))
