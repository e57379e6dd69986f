"""The field MJCF is generated from FieldParams; the shipped file must be that output."""

import math

import mujoco
import pytest

from tasks.assets import models_dir
from tasks.field import FieldParams, field_xml


def test_shipped_field_matches_generator():
    shipped = (models_dir() / "field" / "field.xml").read_text()
    assert shipped == field_xml(), "models/field/field.xml is stale: run `python -m tasks.field`"


def test_field_dimensions_in_the_model():
    p = FieldParams()
    m = mujoco.MjModel.from_xml_string(field_xml(p))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    left = d.site("opponent_goal_left_post").xpos
    right = d.site("opponent_goal_right_post").xpos
    assert left[0] == pytest.approx(p.half_length) and left[1] == pytest.approx(p.goal_width / 2)
    assert right[1] == pytest.approx(-p.goal_width / 2)
    assert m.geom("ball").size[0] == pytest.approx(0.0325)
    assert m.body("ball").mass[0] == pytest.approx(0.057)


def test_non_default_field_builds():
    # Every value differs from the default, so a generator that wrote a default instead of the parameter fails here.
    p = FieldParams(length=6.0, goal_width=1.0, ball_radius=0.05, ball_mass=0.1, ball_damping=0.01,
                    ball_sliding_friction=0.6, ball_rolling_friction=0.004)
    m = mujoco.MjModel.from_xml_string(field_xml(p))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.site("own_goal_left_post").xpos[0] == pytest.approx(-3.0)
    assert d.site("opponent_goal_left_post").xpos[:2] == pytest.approx([3.0, 0.5])
    assert d.site("opponent_goal_right_post").xpos[:2] == pytest.approx([3.0, -0.5])
    ball = m.geom("ball")
    assert ball.size[0] == pytest.approx(0.05) and m.body("ball").mass[0] == pytest.approx(0.1)
    assert ball.friction == pytest.approx([0.6, p.ball_torsional_friction, 0.004])
    assert m.dof_damping[m.joint("ball_root").dofadr[0]] == pytest.approx(0.01)


@pytest.mark.parametrize("kwargs", [{"length": -1.0}, {"ball_mass": 0.0}, {"goal_width": 3.5}, {"margin": float("nan")}])
def test_bad_field_params(kwargs):
    with pytest.raises(ValueError, match="FieldParams"):
        FieldParams(**kwargs)


def test_the_goal_parts_that_do_not_collide_are_out_of_reach():
    import numpy as np

    from tasks.soccer import get_model_and_assets

    model = mujoco.MjModel.from_xml_string(*get_model_and_assets())
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    trunk = model.body("trunk").id

    def chain(body: int) -> float:  # the length of the kinematic chain from the trunk: no pose reaches farther
        return 0.0 if body == trunk else np.linalg.norm(model.body_pos[body]) + chain(model.body_parentid[body])

    robot = [g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] == trunk]
    reach = max(chain(model.geom_bodyid[g]) + np.linalg.norm(model.geom_pos[g]) + model.geom_rbound[g] for g in robot)
    ball = model.geom("ball")
    visual_only = [g for g in range(model.ngeom) if model.geom_bodyid[g] in (model.body("opponent_goal").id,
                                                                               model.body("own_goal").id)
                   and model.geom_contype[g] == model.geom_conaffinity[g] == 0]
    assert {model.geom(g).name for g in visual_only} == {f"{goal}_{part}" for goal in ("opponent_goal", "own_goal")
                                                         for part in ("crossbar", "net_top")}
    def bottom(g: int) -> float:  # the lowest point of the geom's bounding box, in the world
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        zrow = data.geom_xmat[g].reshape(3, 3)[2]
        return float(data.geom_xpos[g][2] + zrow @ centre - np.abs(zrow) @ half)

    lowest = min(bottom(g) for g in visual_only)  # the crossbar's underside, 0.86 m
    # The standing trunk plus its longest kinematic chain (0.58 m), and a ball on the carpet, stay below them.
    assert data.xpos[trunk][2] + reach < lowest
    assert 2 * ball.size[0] < lowest


@pytest.mark.parametrize("name", ["net_thickness", "post_radius", "goal_depth", "line_width", "centre_circle_radius"])
def test_a_zero_geom_size_is_refused_naming_the_parameter(name):
    # Each is a size of a geom: MuJoCo would refuse the generated field, naming the geom instead of the parameter.
    with pytest.raises(ValueError, match=rf"^FieldParams\.{name} must be > 0, got 0$"):
        FieldParams(**{name: 0})


def test_a_carpet_below_the_soles_friction_is_refused():
    """MuJoCo takes the larger of two geoms' friction: a carpet at 0.3 had been accepted and walked as at 1.0."""
    from tasks.field import SOLE_FRICTION, FieldParams

    model = mujoco.MjModel.from_xml_path(str(models_dir() / "robosapien" / "robosapien.xml"))
    for side in ("l", "r"):
        assert model.geom(f"{side}_foot_col").friction[0] == SOLE_FRICTION
    with pytest.raises(ValueError, match=r"carpet_friction must be >= 1, the robot's soles'.*0.3 would change nothing"):
        FieldParams(carpet_friction=0.3)
    assert FieldParams(carpet_friction=1.2).carpet_friction == 1.2


def test_the_robot_foot_reach_is_the_models_sole_corner():
    import numpy as np

    from tasks.field import ROBOT_FOOT_REACH

    model = mujoco.MjModel.from_xml_path(str(models_dir() / "robosapien" / "robosapien.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    trunk = data.body("trunk").xpos[:2]
    corners = []
    for side in ("l", "r"):
        g = data.geom(f"{side}_foot_col")
        half = model.geom(f"{side}_foot_col").size
        for sx in (-1, 1):
            for sy in (-1, 1):
                corners.append(g.xpos + g.xmat.reshape(3, 3) @ (half * [sx, sy, 1]))
    reach = max(np.hypot(*(c[:2] - trunk)) for c in corners)
    assert ROBOT_FOOT_REACH == pytest.approx(reach, abs=1e-6)


def test_the_centre_circle_must_keep_the_scoring_balls_clear_of_the_feet():
    import numpy as np

    import tasks

    with pytest.raises(ValueError, match=r"^FieldParams\.centre_circle_radius must be >= 0\.09815 m with ball_radius "
                                         r"0\.0325, so that the scoring test's ball, on the circle, starts clear of the "
                                         r"robot's feet at its far point, got 0\.03$"):
        FieldParams(centre_circle_radius=0.03)
    with pytest.raises(ValueError, match=r"must be >= 0\.1211 m with ball_radius 0\.065"):
        FieldParams(centre_circle_radius=0.1, ball_radius=0.065)  # a bigger ball needs a bigger circle
    # On the smallest circle accepted, every one of the ten balls starts apart from every robot geom.
    field = FieldParams(centre_circle_radius=FieldParams().min_centre_circle_radius)
    env = tasks.load("scoring_test", field=field)
    m, d = env.physics.model.ptr, env.physics.data.ptr
    ball, trunk = m.geom("ball").id, m.body("trunk").id
    robot = [g for g in range(m.ngeom) if m.body_rootid[m.geom_bodyid[g]] == trunk and m.geom_contype[g]]
    gaps = []
    for _ in range(10):
        env.reset()
        gaps.append(min(mujoco.mj_geomDistance(m, d, ball, g, 1.0, None) for g in robot))
        start = env.physics.ball_position()
        env.step(1)  # walking away from it leaves the ball where it was (0.03 m ejected it 8.7 cm and lifted it)
        np.testing.assert_allclose(env.physics.ball_position(), start, atol=2e-4)
    assert min(gaps) > 0 and np.argmin(gaps) in (0, 9)  # the nearest are the balls at +-81 degrees


def test_a_field_larger_than_the_observation_space_allows_is_refused():
    from tasks.field import FIELD_DIAGONAL_MAX

    with pytest.raises(ValueError, match=r"^FieldParams: a field of length 1000, width 3\.0, margin 0\.75 and goal_depth "
                                         r"0\.5 is 1002 m across; it must be at most 20 m \(tasks\.field\."
                                         r"FIELD_DIAGONAL_MAX\), what the observation space's bounds leave a field$"):
        FieldParams(length=1000)
    assert FieldParams().diagonal == pytest.approx(7.5)  # 6 m x 4.5 m of carpet
    # a goal deeper than the margin stands out of the carpet, and counts
    assert FieldParams(goal_depth=1.0).diagonal == pytest.approx(2 * math.hypot(2.25 + 1.02, 2.25))
    side = FIELD_DIAGONAL_MAX / math.sqrt(2) - 2 * 0.75  # a square field just inside the bound
    assert FieldParams(length=side, width=side).diagonal == pytest.approx(FIELD_DIAGONAL_MAX)
    with pytest.raises(ValueError, match="must be at most 20 m"):
        FieldParams(length=side + 1e-3, width=side)


def test_field_sizes_are_checked_as_the_floats_they_are_computed_with():
    """An int beyond a float's range (JSON reads 400 digits as one) had raised OverflowError out of the check."""
    import numpy as np

    from tasks.field import FieldParams

    with pytest.raises(ValueError, match=r"FieldParams.length must be a finite number >= 0, got 1000"):
        FieldParams(length=10**400)
    field = FieldParams(length=np.float32(4.5))
    assert field.length == 4.5 and type(field.length) is float  # a plain number, as config.json records it
