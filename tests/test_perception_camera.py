"""Camera geometry: intrinsics, extrinsics, ground projection and the level (upright) view, on hand-computed cases."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from tasks.assets import model_path
from tasks.perception.camera import (
    CameraConfigError,
    CameraModel,
    Extrinsics,
    Intrinsics,
    Upright,
    from_mujoco,
    read_json,
)


def _cam(pitch_deg: float = 45.0, height: float = 1.0, fovy: float = 60.0) -> CameraModel:
    # Optical centre `height` above the floor: trunk at height - 0.1, camera 0.1 above the trunk origin.
    return CameraModel(Intrinsics.from_fovy(320, 240, fovy),
                       Extrinsics.from_angles((0.0, 0.0, 0.1), pitch_deg, trunk_height=height - 0.1))


def test_fovy_gives_the_focal_length_and_centre():
    k = Intrinsics.from_fovy(320, 240, 60.0)
    assert k.fx == pytest.approx(120 / math.tan(math.radians(30)))
    assert (k.cx, k.cy) == (159.5, 119.5)
    assert k.fovy_deg == pytest.approx(60.0)
    assert k.fovx_deg == pytest.approx(math.degrees(2 * math.atan(160 / k.fx)))


def test_centre_pixel_of_a_45_degree_camera_meets_the_ground_one_height_ahead():
    cam = _cam(45.0, 1.0)
    xy = cam.ground_points(np.array([159.5, 119.5]))
    assert xy == pytest.approx([1.0, 0.0], abs=1e-12)


def test_off_centre_pixel_by_hand():
    # Ray t * x_cam + z_cam with x_cam = (0, -1, 0), z_cam = (cos 45, 0, -sin 45) meets z = 0 at (1, -sqrt(2) t).
    cam = _cam(45.0, 1.0)
    t = 0.2
    xy = cam.ground_points(np.array([159.5 + cam.intrinsics.fx * t, 119.5]))
    assert xy == pytest.approx([1.0, -math.sqrt(2) * t], abs=1e-12)


def test_a_raised_plane_and_a_pixel_above_the_horizon():
    cam = _cam(45.0, 1.0)
    # The plane z = 0.5 is met half as far ahead.
    assert cam.ground_points(np.array([159.5, 119.5]), plane_z=0.5) == pytest.approx([0.5, 0.0], abs=1e-12)
    level = _cam(0.0, 1.0)
    # A level camera's upper half looks above the horizon: no ground there.
    assert np.all(np.isnan(level.ground_points(np.array([159.5, 50.0]))))


def test_projection_and_back_projection_agree():
    cam = _cam(30.0, 0.325)
    rng = np.random.default_rng(0)
    pts = np.stack([rng.uniform(0.3, 4.0, 50), rng.uniform(-1.5, 1.5, 50), np.zeros(50)], axis=1)
    uv = cam.project_ego(pts)
    assert cam.ground_points(uv) == pytest.approx(pts[:, :2], abs=1e-9)
    # With a tilted trunk, too.
    att = {"trunk_roll": 0.05, "trunk_pitch": -0.08}
    assert cam.ground_points(cam.project_ego(pts, **att), **att) == pytest.approx(pts[:, :2], abs=1e-9)


def test_extrinsics_angles_round_trip():
    ex = Extrinsics.from_angles((0.03, -0.01, 0.08), 25.0, yaw_deg=-7.0, roll_deg=3.0, trunk_height=0.245)
    assert ex.angles_deg() == pytest.approx((25.0, -7.0, 3.0))
    again = Extrinsics.from_dict(json.loads(json.dumps(ex.to_dict())))
    assert again.rotation == pytest.approx(ex.rotation)
    assert again.position == pytest.approx(ex.position)


def test_the_robots_head_camera():
    model = mujoco.MjModel.from_xml_path(str(model_path("robosapien", "robosapien.xml")))
    cam = from_mujoco(model, "head_cam")
    pitch, yaw, roll = cam.extrinsics.angles_deg()
    assert (pitch, yaw, roll) == pytest.approx((40.0, 0.0, 0.0), abs=1e-3)
    _, centre = cam.pose_ego()
    assert centre[2] == pytest.approx(0.325, abs=1e-9)  # the model's documented 32.5 cm
    # The lens's fovy (between the top and bottom edges, distortion included) is the model's, and its distortion the
    # model's custom numeric head_cam_dist.
    assert cam.intrinsics.fovy_deg == pytest.approx(float(model.cam_fovy[model.camera("head_cam").id]))
    assert cam.intrinsics.dist == tuple(model.numeric("head_cam_dist").data)


def test_upright_view_makes_vertical_lines_columns():
    cam = _cam(30.0, 0.325)
    up = Upright(cam)
    line = np.array([[2.0, 0.6, z] for z in np.linspace(0.0, 0.3, 7)])
    uv = cam.project_ego(line)
    assert np.ptp(uv[:, 0]) > 3  # leaning in the real image
    uv_v = up.from_image(uv)
    assert np.ptp(uv_v[:, 0]) < 1e-6  # a column in the level view
    assert up.to_image(uv_v) == pytest.approx(uv, abs=1e-6)


@pytest.mark.parametrize("kw, match", [
    ({"width": 0}, "width must be a positive integer"),
    ({"fx": -1.0}, "focal lengths must be > 0"),
    ({"cy": float("nan")}, "cy must be finite"),
    ({"dist": (0.1, 0.2, 0.3)}, "dist must have"),
    # finite but no lens: 1e300 had overflowed the level view into an OpenCV traceback, 1e-9 and a principal point
    # far outside the image had measured nothing, exit 0
    ({"fx": 1e300, "fy": 1e300}, r"focal lengths must be 0.05 to 100 x the image's larger side \(320 px\)"),
    ({"fx": 1e-9}, "focal lengths must be 0.05 to 100"),
    ({"cx": 1e9}, "the principal point must lie in the 320 x 240 image, got cx=1000000000.0"),
    ({"cy": -3.0}, "the principal point must lie in the 320 x 240 image"),
])
def test_bad_intrinsics(kw, match):
    args = {"width": 320, "height": 240, "fx": 200.0, "fy": 200.0, "cx": 160.0, "cy": 120.0} | kw
    with pytest.raises(CameraConfigError, match=match):
        Intrinsics(**args)


def test_bad_fov_extrinsics_and_camera_names():
    with pytest.raises(CameraConfigError, match="fovy_deg must be in"):
        Intrinsics.from_fovy(320, 240, 190.0)
    with pytest.raises(CameraConfigError, match="proper 3x3 rotation"):
        Extrinsics((0.0, 0.0, 0.0), np.eye(3) * 2, 0.2)
    with pytest.raises(CameraConfigError, match="trunk_height must be > 0"):
        Extrinsics.from_angles((0.0, 0.0, 0.0), 30.0, trunk_height=0.0)
    model = mujoco.MjModel.from_xml_path(str(model_path("robosapien", "robosapien.xml")))
    with pytest.raises(CameraConfigError, match=r"camera 'nose_cam' not found.*head_cam"):
        from_mujoco(model, "nose_cam")


def test_bad_intrinsics_json(tmp_path):
    with pytest.raises(CameraConfigError, match="missing field 'camera_matrix'"):
        Intrinsics.from_dict({"image_size": [320, 240]})
    with pytest.raises(CameraConfigError, match="camera_matrix must be"):
        Intrinsics.from_dict({"image_size": [320, 240], "camera_matrix": [[1, 0], [0, 1]]})
    with pytest.raises(CameraConfigError, match="image_size must be"):
        Intrinsics.from_dict({"image_size": [320.5, 240], "camera_matrix": np.eye(3).tolist()})
    bad = tmp_path / "calib.json"
    bad.write_text("{not json")
    with pytest.raises(CameraConfigError, match=r"calib.json: not readable JSON"):
        read_json(bad, "calibration")
    with pytest.raises(CameraConfigError, match="file not found"):
        read_json(tmp_path / "missing.json", "calibration")


def test_scaling_keeps_the_field_of_view_and_refuses_another_aspect():
    k = Intrinsics.from_fovy(640, 480, 60.0)
    half = k.scaled(320, 240)
    assert half.fovy_deg == pytest.approx(60.0)
    assert (half.cx, half.cy) == pytest.approx((159.5, 119.5))
    with pytest.raises(CameraConfigError, match="aspect ratio differs"):
        k.scaled(320, 320)
