"""The head camera's wide-angle lens: its model, the warped render, and what it sees at the feet and far away."""

import math

import numpy as np
import pytest

import tasks
from tasks.perception.camera import CameraConfigError, Intrinsics, check_monotonic
from tasks.perception.lens import LensWarp
from tasks.perception.sim import CameraPerception


def test_fovy_of_a_distorted_lens_is_between_the_image_edges():
    intr = Intrinsics.from_fovy(320, 240, 100.0, (-0.08, 0.005, 0.0, 0.0))
    assert intr.fovy_deg == pytest.approx(100.0, abs=1e-6)
    pinhole = Intrinsics.from_fovy(320, 240, 100.0)
    assert intr.fx > pinhole.fx  # barrel distortion: more pixels per radian at the centre, fewer at the edges
    # Rays and projection invert each other across the whole frame, corners included.
    uv = np.array([[0.0, 0.0], [319.0, 239.0], [159.5, 119.5], [40.0, 200.0]])
    np.testing.assert_allclose(intr.project(intr.rays(uv)), uv, atol=1e-3)


def test_a_folding_lens_is_rejected():
    with pytest.raises(CameraConfigError, match="not monotonic"):
        check_monotonic((-0.3, 0.0, 0.0, 0.0), 70.0, "camera 'head_cam'")
    with pytest.raises(CameraConfigError, match="folds"):
        Intrinsics.from_fovy(320, 240, 150.0, (-0.5, 0.0, 0.0, 0.0))


def test_lens_warp_puts_each_ray_where_the_pinhole_render_has_it():
    intr = Intrinsics.from_fovy(320, 240, 100.0, (-0.08, 0.005, 0.0, 0.0))
    warp = LensWarp(intr, render_scale=1.25)
    wr, hr = warp.render_size
    assert (wr, hr) == (400, 300)
    # A pinhole render whose pixel values encode their own column: the warped image then says which render column each
    # output pixel took, which must be the render column of that pixel's ray.
    cols = np.tile(np.arange(wr, dtype=np.float32), (hr, 1))
    out = warp.warp(cols)
    ray = intr.rays(np.array([250.0, 30.0]))
    f = warp.render_focal
    assert out[30, 250] == pytest.approx(f * ray[0] + 0.5 * (wr - 1), abs=0.04)  # remap interpolates in 1/32 px
    assert warp.render_fovy_deg > intr.fovy_deg  # the corners reach further off axis than the edges' middles


@pytest.fixture(scope="module")
def scene():
    env = tasks.load("scoring_test", seed=0)
    env.reset()
    cp = CameraPerception(env.physics)
    yield env.physics, cp
    cp.close()


@pytest.mark.parametrize("ahead, side", [(0.10, 0.0), (0.12, 0.04), (0.6, -0.3), (2.5, 0.4)])
def test_the_ball_is_seen_at_the_feet_and_far_away(scene, ahead, side):
    ph, cp = scene
    x, y, heading = ph.robot_pose()
    c, s = math.cos(heading), math.sin(heading)
    ph.place_ball(x + c * ahead - s * side, y + s * ahead + c * side)
    ph.forward()
    ball = cp.ego_measurements(ph).ball
    assert ball is not None
    err = math.hypot(ball.xy[0] - ahead, ball.xy[1] - side)
    assert err < 0.02 + 0.05 * ahead  # 2 cm at the feet, about 5 % of the range far away
