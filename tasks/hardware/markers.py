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
ROBOT_MARKER_ID = 0
CORNER_MARKER_IDS = (1, 2, 3, 4)


def dictionary() -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(DICTIONARY)


def corner_positions(field: FieldParams) -> dict[int, tuple[float, float]]:
    """Field positions (m) of the corner markers' centres, by id (the module doc's layout)."""
    hl, hw = field.half_length, field.half_width
    return {1: (-hl, hw), 2: (hl, hw), 3: (hl, -hw), 4: (-hl, -hw)}


def marker_image(marker_id: int, side_px: int = 200, border_cells: int = 1) -> np.ndarray:
    """The marker as a grey image with a white quiet zone of `border_cells` cells (printable)."""
    inner = cv2.aruco.generateImageMarker(dictionary(), marker_id, side_px)
    cell = side_px // 6  # 4x4 data cells plus the black border, one cell each side
    return cv2.copyMakeBorder(inner, cell * border_cells, cell * border_cells, cell * border_cells,
                              cell * border_cells, cv2.BORDER_CONSTANT, value=255)


def paste_marker(frame: np.ndarray, marker_id: int, corners_px: np.ndarray) -> None:
    """Draw marker `marker_id` (black border to black border) onto a BGR/RGB frame in place, its corners 0-3 (OpenCV's
    order: top-left, top-right, bottom-right, bottom-left of the printed image) at `corners_px` (4 x 2)."""
    side = 120
    img = cv2.aruco.generateImageMarker(dictionary(), marker_id, side)
    src = np.array([[0, 0], [side, 0], [side, side], [0, side]], np.float32)
    warp = cv2.getPerspectiveTransform(src, np.asarray(corners_px, np.float32))
    h, w = frame.shape[:2]
    patch = cv2.warpPerspective(img, warp, (w, h), flags=cv2.INTER_LINEAR, borderValue=0)
    mask = cv2.warpPerspective(np.full_like(img, 255), warp, (w, h), flags=cv2.INTER_NEAREST, borderValue=0)
    # A white quiet zone around the marker, as on paper, so the detector finds its black border.
    zone = cv2.dilate(mask, np.ones((5, 5), np.uint8), iterations=2)
    frame[zone > 0] = 255
    frame[mask > 0] = np.repeat(patch[mask > 0][:, None], frame.shape[2], axis=1)


def square_corners(centre: tuple[float, float], heading: float, size: float) -> np.ndarray:
    """Field coordinates (4 x 2) of a flat square marker's corners 0-3, its top edge towards `heading`."""
    c, s = np.cos(heading), np.sin(heading)
    fwd, left = np.array([c, s]), np.array([-s, c])
    h = 0.5 * size
    centre_v = np.asarray(centre, float)
    # Seen from above with +y to the left of +x: top-left is forward-left, top-right forward-right.
    return np.array([centre_v + h * fwd + h * left, centre_v + h * fwd - h * left,
                     centre_v - h * fwd - h * left, centre_v - h * fwd + h * left])
