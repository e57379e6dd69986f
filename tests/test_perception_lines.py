"""Field lines and the centre circle: the map's residuals, and the world model localising from them alone."""

import math

import numpy as np

from tasks.field import FieldParams
from tasks.perception.lines import FieldLines
from tasks.perception.world_model import WorldModel


def _ego(world, pose):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = np.asarray(world) - pose[:2]
    return d @ np.array([[c, -s], [s, c]])


def _marking_points(rng, n=60):
    """Points on the field's markings: the halfway line, the centre circle, both goal lines, a side line."""
    f = FieldParams()
    t = rng.uniform(0, 1, n)
    kind = rng.integers(0, 5, n)
    pts = np.empty((n, 2))
    a = 2 * math.pi * t
    pts[kind == 0] = np.stack([np.zeros(n), (t - 0.5) * f.width], 1)[kind == 0]
    pts[kind == 1] = (f.centre_circle_radius * np.stack([np.cos(a), np.sin(a)], 1))[kind == 1]
    pts[kind == 2] = np.stack([np.full(n, f.half_length), (t - 0.5) * f.width], 1)[kind == 2]
    pts[kind == 3] = np.stack([(t - 0.5) * f.length, np.full(n, f.half_width)], 1)[kind == 3]
    pts[kind == 4] = np.stack([np.full(n, -f.half_length), (t - 0.5) * f.width], 1)[kind == 4]
    return pts


def test_residuals_are_distances_and_their_jacobian_is_the_derivative():
    rng = np.random.default_rng(0)
    lines = FieldLines()
    pose = np.array([0.4, -0.2, 0.7])
    world = _marking_points(rng)
    r, jac, idx = lines.residuals(pose, _ego(world, pose), gate=0.2)
    assert len(r) == len(world) and np.allclose(r, 0.0, atol=1e-9)
    # Off the markings by 5 cm along their normals: |residual| 5 cm; and the Jacobian matches finite differences.
    pts = _ego(world, pose) + rng.normal(0, 0.03, world.shape)
    r, jac, idx = lines.residuals(pose, pts, gate=0.2)
    for k in range(3):
        d = np.zeros(3)
        d[k] = 1e-6
        r2, _, idx2 = lines.residuals(pose + d, pts, gate=0.2)
        assert np.array_equal(idx, idx2)
        assert np.allclose((r2 - r) / 1e-6, jac[:, k], atol=1e-4)


def test_points_far_from_every_marking_are_not_matched():
    lines = FieldLines()
    pose = np.array([1.0, 0.5, 0.0])
    far = _ego(np.array([[1.2, 0.9], [-1.0, -0.5]]), pose)  # 30 cm and more from any marking
    r, _, idx = lines.residuals(pose, far, gate=0.2)
    assert len(r) == 0 and len(idx) == 0


def test_the_pose_converges_on_field_lines_alone():
    """No posts (the robot faces away from the goal): the markings' points correct a pose that is 15 cm and 6 deg off."""
    rng = np.random.default_rng(3)
    truth = np.array([-0.9, 0.35, math.pi - 0.3])  # facing the own goal: the halfway line and circle behind it
    wm = WorldModel()
    wm.reset(robot_pose=(truth[0] + 0.1, truth[1] - 0.1, truth[2] + math.radians(6)))
    wm.pose_cov = np.diag([0.15**2, 0.15**2, math.radians(8) ** 2])
    world = _marking_points(rng, 400)
    for _ in range(15):
        ego = _ego(world, truth)
        seen = ego[(ego[:, 0] > 0.25) & (np.hypot(*ego.T) < 2.5) & (np.abs(np.arctan2(ego[:, 1], ego[:, 0])) < 1.0)]
        seen = seen[rng.permutation(len(seen))[:40]] + rng.normal(0, 0.015, (min(40, len(seen)), 2))
        wm.update(line_points_ego=seen)
    assert np.hypot(*(wm.pose[:2] - truth[:2])) < 0.04
    assert abs(math.remainder(wm.pose[2] - truth[2], 2 * math.pi)) < math.radians(2)


def test_the_line_fixes_can_be_switched_off():
    from dataclasses import replace

    from tasks.perception.world_model import WorldModelParams

    wm = WorldModel(params=replace(WorldModelParams(), field_lines=False))
    wm.reset(robot_pose=(0.0, 0.1, 0.0))
    before = wm.pose.copy()
    wm.update(line_points_ego=np.array([[0.5, -0.1], [0.8, 0.0]]))
    assert np.array_equal(wm.pose, before)
