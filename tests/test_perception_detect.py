"""Colour segmentation and blob analysis on drawn frames whose answers are known by construction."""

from __future__ import annotations

import base64
import zlib

import cv2
import numpy as np
import pytest

from tasks.perception.detect import ColorRange, DetectorConfig, FrameError, detect

GREEN = (40, 128, 51)
ORANGE = (255, 115, 0)
YELLOW = (242, 217, 25)
WHITE = (255, 255, 255)


def _field(w: int = 320, h: int = 240) -> np.ndarray:
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = GREEN
    img[:30] = 0  # beyond the carpet
    cv2.line(img, (0, 150), (w - 1, 140), WHITE, 3)
    return img


def _disc(img: np.ndarray, u: float, v: float, r: float) -> None:
    # Sub-pixel centre via cv2's fixed-point shift (4 fractional bits).
    cv2.circle(img, (round(u * 16), round(v * 16)), round(r * 16), ORANGE, -1, cv2.LINE_8, 4)


def test_ball_centre_and_radius():
    img = _field()
    _disc(img, 181.25, 97.5, 9.0)
    det = detect(img)
    assert det.ball is not None
    assert (det.ball.u, det.ball.v) == pytest.approx((181.25, 97.5), abs=0.3)
    assert det.ball.radius == pytest.approx(9.0, abs=0.6)
    assert not det.ball.touches_border
    assert det.ball.confidence > 0.8


def test_ball_cut_by_the_border_is_fitted_as_a_circle():
    img = _field()
    _disc(img, 5.0, 200.0, 14.0)  # centre 5 px inside, most of it outside the frame
    det = detect(img)
    assert det.ball is not None and det.ball.touches_border
    assert (det.ball.u, det.ball.v) == pytest.approx((5.0, 200.0), abs=1.0)
    assert det.ball.radius == pytest.approx(14.0, abs=1.0)


def test_no_ball_in_a_frame_without_one():
    img = _field()
    img[40:120, 60:66] = YELLOW  # a post
    cv2.rectangle(img, (200, 60), (230, 64), WHITE, -1)
    assert detect(img).ball is None


def test_small_specks_and_lines_are_not_balls():
    img = _field()
    img[100, 100] = ORANGE  # one pixel
    cv2.line(img, (10, 200), (150, 210), ORANGE, 1)  # a thin orange line: not round
    assert detect(img).ball is None


def test_two_posts_under_a_crossbar():
    img = _field()
    img[0:30] = (60, 60, 60)
    img[10:121, 50:58] = YELLOW  # left post, foot on row 120
    img[10:101, 250:256] = YELLOW  # right post, foot on row 100 (farther)
    img[10:18, 50:256] = YELLOW  # the crossbar joins them at the top
    det = detect(img)
    assert len(det.posts) == 2
    left, right = det.posts
    assert left.u == pytest.approx(53.5) and left.v_bottom == pytest.approx(120.5)
    assert right.u == pytest.approx(252.5) and right.v_bottom == pytest.approx(100.5)
    assert left.foot_visible and right.foot_visible
    assert left.width == 8 and right.width == 6


def test_a_thick_horizontal_bar_alone_is_no_post():
    img = _field()
    img[60:72, 40:200] = YELLOW
    assert detect(img).posts == ()


def test_a_post_into_the_bottom_border_has_no_visible_foot():
    img = _field()
    img[50:240, 100:110] = YELLOW
    (post,) = detect(img).posts
    assert not post.foot_visible


def test_orange_ball_in_front_of_a_post_is_not_a_post_and_vice_versa():
    img = _field()
    img[30:130, 150:160] = YELLOW
    _disc(img, 155.0, 128.0, 8.0)
    det = detect(img)
    assert det.ball is not None and det.ball.u == pytest.approx(155.0, abs=0.5)
    assert len(det.posts) == 1 and det.posts[0].u == pytest.approx(154.5)


# Rows 44-55, columns 246-255 of the emulator's head-camera frame (320 x 240, MJPEG at quality 90, decoded) in the
# first training situation of seed 0, as CameraSource read it: the right yellow post's left edge against the dark net.
# Its rows 4-5, columns 4-5 are one 2 x 2 JPEG chroma block of dark orange (hue 19, V 63-73) that was taken for a
# ball 4.1 m away, beyond the carpet. (np.load of the frame, then base64(zlib(crop.tobytes())).)
_POST_EDGE_JPEG = (
    "eNozMjEyMgFCSyCyMDSwNDJ0tuDwdhDIiGFoKhMyAssaG1qYGltBZN1teII9JApTGTtqJIxMDEDI0NTUxMLSSMfKWNffiTMhWKqu"
    "gGFSizBE1tDAxMzUEihlbaIX5MqTEa3UVsE+vVPCwEQfiIyNzMzNrOwNJZxNZZL9GarS+HvrGedPFDYyMwQioCxQr5OJtKe1UlYY"
    "Q0OO6KQWtkVTxLTMdIAIqB2oxsVCMMhNviSJobNcaGYv67JZQjoWekBkaGoARO7WIlF+6rXZbBPrpRZM4Vk1T0zDRgeIjGw1DKzV"
    "/JyZUyIl20oZZrTzL5vJuW6hoL6zMRBZOOuZOmiHeXPnJSv31rDM7RFZNZd3w2Jhi3Br8zArZ18Ve0+F1AiGukLxWS0MyyZwbZgn"
    "tHWxuHWUnWWEjUeQpoufak48a1ul/IIullVT+DYtENm2RAIAinNhbA==")


def test_the_jpeg_fringe_of_a_post_edge_is_no_ball():
    img = np.frombuffer(zlib.decompress(base64.b64decode(_POST_EDGE_JPEG)), np.uint8).reshape(12, 10, 3)
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    cfg = DetectorConfig()
    assert np.count_nonzero(cfg.ball.mask(hsv)) == 4  # the block is in the ball's colour range ...
    assert np.count_nonzero(cfg.goal.mask(hsv)[7:9, 4:6]) == 4  # ... and the post lies under it
    assert detect(img).ball is None


def test_orange_that_stands_on_a_post_is_no_ball_and_a_ball_on_the_carpet_beside_it_is():
    img = _field()
    img[30:130, 150:160] = YELLOW  # a post on the carpet, its foot on row 129
    img[60:62, 150:152] = (70, 45, 10)  # dark orange on the post's edge: a 2 x 2 compression fringe
    img[90:94, 155:158] = (150, 80, 10)  # orange shading on the post's face
    assert detect(img).ball is None
    img[100:102, 120:122] = ORANGE  # a ball as small, on the carpet beside the post
    ball = detect(img).ball
    assert ball is not None and (ball.u, ball.v) == pytest.approx((120.5, 100.5))


def test_a_ball_at_a_posts_foot_or_at_the_bottom_border_is_still_a_ball():
    img = _field()
    img[30:130, 150:160] = YELLOW
    _disc(img, 165.0, 126.0, 5.0)  # beside the post's foot: the carpet under it, the post behind it
    ball = detect(img).ball
    assert ball is not None and ball.u == pytest.approx(165.0, abs=0.5)
    img = _field()
    img[200:240, 100:110] = YELLOW
    _disc(img, 105.0, 234.0, 4.0)  # cut by the bottom border: nothing under it to look at
    assert detect(img).ball is not None


@pytest.mark.parametrize("frame, match", [
    (None, "no image"),
    ("a picture", "expected a numpy array"),
    (np.zeros((240, 320), np.uint8), "H x W x 3"),
    (np.zeros((240, 320, 3), np.float32), "dtype uint8"),
    (np.zeros((4, 4, 3), np.uint8), "at least 8 x 8"),
])
def test_unreadable_frames_get_clear_errors(frame, match):
    with pytest.raises(FrameError, match=match):
        detect(frame)


def test_detector_config_validation():
    with pytest.raises(ValueError, match="h_hi must be an integer in"):
        ColorRange(10, 200, 100, 50)
    with pytest.raises(ValueError, match="unknown field"):
        DetectorConfig.from_dict({"ball_min_aera": 3})
    with pytest.raises(ValueError, match="ball_base_gap must be an integer >= 0"):
        DetectorConfig(ball_base_gap=-1)
    assert DetectorConfig.from_dict({"ball_base_gap": 0}).ball_base_gap == 0
    with pytest.raises(ValueError, match="ball must be an object"):
        DetectorConfig.from_dict({"ball": [1, 2, 3, 4]})
    cfg = DetectorConfig.from_dict({"ball": {"h_lo": 170, "h_hi": 15, "s_min": 100, "v_min": 40}})
    assert cfg.ball.h_lo == 170  # a red-orange range that wraps around hue 0
    hsv = np.array([[[175, 200, 200], [5, 200, 200], [90, 200, 200]]], np.uint8)
    assert cfg.ball.mask(hsv).ravel().tolist() == [255, 255, 0]
