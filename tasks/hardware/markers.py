"""The overhead tracker's ArUco markers: the dictionary, which id marks what, and drawing a marker into a frame.

One 4x4 ArUco dictionary (`DICT_4X4_50`: 50 ids, large cells, robust at a few pixels per cell). Id 0 is the robot's
head marker; ids 1-4 lie flat on the four field corners for the homography (marker centre on the corner point):

    id 1: (-L/2, +W/2)   id 2: (+L/2, +W/2)   id 3: (+L/2, -W/2)   id 4: (-L/2, -W/2)     (+x: the attacked goal)

The head marker is mounted flat on top of the head with the top edge of its printed image towards the robot's face,
so the vector from its centre to the middle of its top edge (corners 0 and 1 in OpenCV's order) is the heading.
Print with `python -m tasks.hardware markers --out DIR` (PNG files, one per id).
"""

from __future__ import annotations

import cv2
import numpy as np

from tasks.field import FieldParams

DICTIONARY = cv2.aruco.DICT_4X4_50
# Every id the dictionary holds: one outside it can never be seen, so a tracker told to follow it would wait forever.
MARKER_IDS = range(cv2.aruco.getPredefinedDictionary(DICTIONARY).bytesList.shape[0])
ROBOT_MARKER_ID = 0
# The corner markers, in the order they go round the field: id -> the corner (signs of x and y) it lies on.
CORNER_SIGNS = {1: (-1, 1), 2: (1, 1), 3: (1, -1), 4: (-1, -1)}
CORNER_MARKER_IDS = tuple(CORNER_SIGNS)
CORNER_NAMES = tuple(f"{i} ({'-+'[sx > 0]}L/2, {'-+'[sy > 0]}W/2)" for i, (sx, sy) in CORNER_SIGNS.items())
CORNER_MARKER_SIZE_M = 0.2  # the corner markers' black square, edge to edge: advice for printing (the homography uses
                            # their centres only), and the size the emulator's overhead view draws them at


def dictionary() -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(DICTIONARY)


def corner_positions(field: FieldParams) -> dict[int, tuple[float, float]]:
    """Field positions (m) of the corner markers' centres, by id (the module doc's layout)."""
    hl, hw = field.half_length, field.half_width
    return {i: (sx * hl, sy * hw) for i, (sx, sy) in CORNER_SIGNS.items()}


def marker_image(marker_id: int, side_px: int = 200, border_cells: int = 1) -> np.ndarray:
    """The marker as a grey image with a white quiet zone of `border_cells` cells (printable)."""
    inner = cv2.aruco.generateImageMarker(dictionary(), marker_id, side_px)
    cell = side_px // 6  # 4x4 data cells plus the black border, one cell each side
    return cv2.copyMakeBorder(inner, cell * border_cells, cell * border_cells, cell * border_cells,
                              cell * border_cells, cv2.BORDER_CONSTANT, value=255)


def paste_marker(frame: np.ndarray, marker_id: int, corners_px: np.ndarray) -> None:
    """Draw marker `marker_id` (black border to black border) onto a BGR/RGB frame in place, its corners 0-3 (OpenCV's
    order: top-left, top-right, bottom-right, bottom-left of the printed image) at `corners_px` (4 x 2)."""
    side, cell = 120, 20
    # The printed plate: the marker and a white border of one cell (the quiet zone the detector needs).
    img = marker_image(marker_id, side, border_cells=1)
    src = np.array([[cell, cell], [cell + side, cell], [cell + side, cell + side], [cell, cell + side]], np.float32)
    dst = np.asarray(corners_px, np.float32)
    # Warp into the plate's bounding box only: whole-frame warps would dominate the emulator's frame time.
    outer = cv2.perspectiveTransform(np.array([[[0, 0]], [[img.shape[1], 0]], [[img.shape[1], img.shape[0]]],
                                               [[0, img.shape[0]]]], np.float32),
                                     cv2.getPerspectiveTransform(src, dst))[:, 0]
    h, w = frame.shape[:2]
    x0, y0 = np.maximum(np.floor(outer.min(axis=0)).astype(int) - 1, 0)
    x1, y1 = np.minimum(np.ceil(outer.max(axis=0)).astype(int) + 2, (w, h))
    if x1 <= x0 or y1 <= y0:
        return
    warp = cv2.getPerspectiveTransform(src, dst - np.array([x0, y0], np.float32))
    size = (int(x1 - x0), int(y1 - y0))
    patch = cv2.warpPerspective(img, warp, size, flags=cv2.INTER_AREA, borderValue=0)
    mask = cv2.warpPerspective(np.full_like(img, 255), warp, size, flags=cv2.INTER_LINEAR, borderValue=0)
    alpha = (mask.astype(np.float32) / 255.0)[..., None]
    roi = frame[y0:y1, x0:x1]
    roi[:] = (roi * (1 - alpha) + patch[..., None] * alpha).astype(np.uint8)


def square_corners(centre: tuple[float, float], heading: float, size: float) -> np.ndarray:
    """Field coordinates (4 x 2) of a flat square marker's corners 0-3, its top edge towards `heading`."""
    c, s = np.cos(heading), np.sin(heading)
    fwd, left = np.array([c, s]), np.array([-s, c])
    h = 0.5 * size
    centre_v = np.asarray(centre, float)
    # Seen from above with +y to the left of +x: top-left is forward-left, top-right forward-right.
    return np.array([centre_v + h * fwd + h * left, centre_v + h * fwd - h * left,
                     centre_v - h * fwd - h * left, centre_v - h * fwd + h * left])
