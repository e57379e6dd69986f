"""The four gait primitives: API contract, displacement targets, no falls, and dribbling a ball."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tasks import calibrate
from tasks.actions import PAUSE_DURATION
from tasks.assets import model_path
from tasks.gait import (
    ACTION_DURATION,
    ACTION_NAMES,
    MACRO_DURATION,
    GaitParams,
    macro_ctrl,
    neutral_ctrl,
)
from tests.conftest import SMALL

SCENE_XML = model_path("robosapien", "scene.xml")
# Per-macro-action targets (brief / paper): Δx in m, Δyaw in deg.
FORWARD_DX = (0.10, 0.15)
BACKWARD_DX = (-0.12, -0.06)
TURN_DEG = (20.0, 40.0)
TURN_MAX_TRANSLATION = 0.05


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SCENE_XML))


def _pose(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, float]:
    trunk = model.body("trunk").id
    xmat = data.xmat[trunk].reshape(3, 3)
    return data.xpos[trunk, :2].copy(), float(np.arctan2(xmat[1, 0], xmat[0, 0]))


def _step_macro(model: mujoco.MjModel, data: mujoco.MjData, ctrl: np.ndarray) -> float:
    """Plain mj_step loop over one macro action; returns the largest trunk tilt (deg)."""
    trunk = model.body("trunk").id
    worst = 0.0
    for row in ctrl:
        data.ctrl[:] = row
        mujoco.mj_step(model, data)
        worst = max(worst, float(np.degrees(np.arccos(np.clip(data.xmat[trunk][8], -1, 1)))))
    return worst


def _displacements(model: mujoco.MjModel, action: int, reps: int) -> np.ndarray:
    """(reps, 3): Δx, Δy (m, egocentric) and Δyaw (deg) of consecutive repetitions from the home keyframe."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    ctrl = macro_ctrl(model, action)
    out = []
    for _ in range(reps):
        p0, y0 = _pose(model, data)
        assert _step_macro(model, data, ctrl) < 45.0
        p1, y1 = _pose(model, data)
        c, s = np.cos(y0), np.sin(y0)
        d = p1 - p0
        dyaw = np.degrees((y1 - y0 + np.pi) % (2 * np.pi) - np.pi)
        out.append((c * d[0] + s * d[1], -s * d[0] + c * d[1], dyaw))
    return np.array(out)


# -- API ----------------------------------------------------------------------------------------------------------------
def test_constants() -> None:
    assert ACTION_NAMES == ("walk_forward", "walk_backward", "turn_right", "turn_left")
    assert (ACTION_DURATION, PAUSE_DURATION, MACRO_DURATION) == (3.2, 0.4, 3.6)


@pytest.mark.parametrize("timestep", [0.005, 0.002])
def test_macro_ctrl_shape_and_determinism(scene, timestep) -> None:
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    model.opt.timestep = timestep
    for action in range(4):
        a = macro_ctrl(model, action)
        assert a.shape == (round(MACRO_DURATION / timestep), model.nu)
        np.testing.assert_array_equal(a, macro_ctrl(model, action))
        assert np.all(a >= model.actuator_ctrlrange[:, 0]) and np.all(a <= model.actuator_ctrlrange[:, 1])
        a[:] = 1.0  # the caller owns its copy: the cache must not change
        assert not np.array_equal(macro_ctrl(model, action), a)


def test_actions_differ_and_start_and_end_neutral(scene) -> None:
    ctrls = [macro_ctrl(scene, a) for a in range(4)]
    for i in range(4):
        for j in range(i + 1, 4):
            assert not np.allclose(ctrls[i], ctrls[j])
    dt = scene.opt.timestep
    for c in ctrls:
        np.testing.assert_allclose(c[0], neutral_ctrl(scene), atol=1e-9)
        pause = c[round(ACTION_DURATION / dt) :]
        np.testing.assert_array_equal(pause, np.broadcast_to(neutral_ctrl(scene), pause.shape))


def test_time_scale_stretches_gait_and_pads_with_neutral(scene) -> None:
    dt = scene.opt.timestep
    fast, slow = macro_ctrl(scene, 0, time_scale=0.95), macro_ctrl(scene, 0, time_scale=1.05)
    assert fast.shape == slow.shape == macro_ctrl(scene, 0).shape
    end_fast = round(ACTION_DURATION * 0.95 / dt)
    assert np.all(fast[end_fast + 1 :] == 0.0)
    assert np.any(slow[end_fast + 1 : round(ACTION_DURATION * 1.05 / dt) - 1] != 0.0)


def test_neutral_ctrl_matches_home_keyframe(scene) -> None:
    np.testing.assert_array_equal(neutral_ctrl(scene), scene.key_ctrl[scene.key("home").id])


@pytest.mark.parametrize("bad", [-1, 4, 1.0, "walk_forward", None, True])
def test_bad_action_is_rejected(scene, bad) -> None:
    with pytest.raises(ValueError, match="action"):
        macro_ctrl(scene, bad)


@pytest.mark.parametrize("bad", [0.0, -1.0, 0.7, 1.2, float("nan"), "1"])
def test_bad_time_scale_is_rejected(scene, bad) -> None:
    with pytest.raises(ValueError, match="time_scale"):
        macro_ctrl(scene, 0, time_scale=bad)


def test_bad_params_are_rejected() -> None:
    with pytest.raises(ValueError, match="cycles"):
        GaitParams(cycles=0)
    with pytest.raises(ValueError, match="stride_forward"):
        GaitParams(stride_forward=float("inf"))
    with pytest.raises(ValueError, match="turn"):
        GaitParams(turn=-0.1)


def test_params_from_calibration_json(tmp_path) -> None:
    path = tmp_path / "calibration.json"
    path.write_text('{"stride_forward": 0.1, "turn": 0.05}')
    params = GaitParams.from_json(path)
    assert (params.stride_forward, params.turn, params.tip) == (0.1, 0.05, GaitParams().tip)
    assert GaitParams.from_dict(params.to_dict()) == params
    path.write_text('{"strid_forward": 0.1}')
    with pytest.raises(ValueError, match="calibration.json.*strid_forward"):
        GaitParams.from_json(path)
    path.write_text('{"turn": -1}')
    with pytest.raises(ValueError, match="calibration.json.*turn"):
        GaitParams.from_json(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="calibration.json.*JSON"):
        GaitParams.from_json(path)


HUGE = "1" * 400  # an int JSON reads, which no float holds


@pytest.mark.parametrize("content, message", [
    (f'{{"turn": {HUGE}}}', r"GaitParams\.turn must be a finite number, got 1111"),
    (f'{{"ramp": {HUGE}}}', r"GaitParams\.ramp must be a finite number, got 1111"),
    (f'{{"cycles": {HUGE}, "ramp": 0}}', r"GaitParams\.cycles must be an int in \[1, 16\], got 1111"),
    ('{"cycles": 17}', r"GaitParams\.cycles must be an int in \[1, 16\], got 17"),
    ('{"turn": ' + "1" * 5000 + "}", r"not valid JSON \(Exceeds the limit \(4300 digits\)"),
])
def test_a_huge_number_in_a_gait_file_is_one_clear_line(tmp_path, content, message) -> None:
    path = tmp_path / "gait.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=r"gait\.json: " + message) as err:
        GaitParams.from_json(path)
    assert "\n" not in str(err.value)


def test_the_emulator_cli_exits_2_on_a_huge_number_in_its_gait(tmp_path, capsys) -> None:
    import io

    from tasks.hardware.cli import main

    path = tmp_path / "gait.json"
    path.write_text(f'{{"cycles": {HUGE}, "ramp": 0}}')
    assert main(["emulator", "--gait", str(path)], stdout=io.StringIO()) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--gait: " in err and "GaitParams.cycles must be an int in [1, 16]" in err, err


def test_numpy_scalars_are_numbers_and_become_plain_ones(scene) -> None:
    params = GaitParams.from_dict({"cycles": np.int64(2), "turn": np.float32(0.5), "ramp": np.int32(1)})
    assert (params.cycles, params.turn, params.ramp) == (2, 0.5, 1.0)
    assert (type(params.cycles), type(params.turn)) == (int, float)  # what a run's config.json records
    assert params == GaitParams(cycles=2, turn=0.5, ramp=1.0)
    macro_ctrl(scene, 2, params=params)
    for field, bad in (("cycles", np.bool_(True)), ("cycles", np.float64(2.0)), ("tip", np.bool_(False))):
        with pytest.raises(ValueError, match=f"GaitParams.{field} must be"):
            GaitParams(**{field: bad})


def test_actuators_found_by_name_in_a_bigger_model() -> None:
    """The robot attached under a prefix into a world with another actuator: columns follow the names."""
    plain = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    world = mujoco.MjSpec()
    world.option.timestep = plain.opt.timestep
    world.option.integrator = plain.opt.integrator
    slider = world.worldbody.add_body(name="cart")
    slider.add_joint(name="slide", type=mujoco.mjtJoint.mjJNT_SLIDE)
    slider.add_geom(size=[0.01, 0, 0])
    world.add_actuator(name="cart_act", target="slide", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    robot = mujoco.MjSpec.from_file(str(model_path("robosapien", "robosapien.xml")))
    frame = world.worldbody.add_frame()
    frame.attach_body(robot.body("trunk"), "robosapien/", "")
    model = world.compile()
    ctrl, ref = macro_ctrl(model, 2), macro_ctrl(plain, 2)
    assert ctrl.shape[1] == model.nu == plain.nu + 1
    cart = model.actuator("cart_act").id
    assert np.all(ctrl[:, cart] == 0.0)
    for i in range(plain.nu):
        name = mujoco.mj_id2name(plain, mujoco.mjtObj.mjOBJ_ACTUATOR, i)
        np.testing.assert_array_equal(ctrl[:, model.actuator("robosapien/" + name).id], ref[:, i])


def test_missing_robot_is_a_clear_error() -> None:
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="l_hip_pitch_act|waist_roll_act"):
        macro_ctrl(model, 0)


# -- physics --------------------------------------------------------------------------------------------------------
def test_walk_forward_displacement(scene) -> None:
    d = _displacements(scene, 0, reps=3)
    assert np.all((FORWARD_DX[0] <= d[:, 0]) & (d[:, 0] <= FORWARD_DX[1])), d
    assert np.all(np.abs(d[:, 1]) < 0.03) and np.all(np.abs(d[:, 2]) < 10), d


def test_walk_backward_displacement(scene) -> None:
    d = _displacements(scene, 1, reps=3)
    assert np.all((BACKWARD_DX[0] <= d[:, 0]) & (d[:, 0] <= BACKWARD_DX[1])), d
    assert np.all(np.abs(d[:, 1]) < 0.03) and np.all(np.abs(d[:, 2]) < 10), d


@pytest.mark.parametrize(("action", "sign"), [(2, -1.0), (3, 1.0)], ids=["turn_right", "turn_left"])
def test_turn_displacement(scene, action, sign) -> None:
    d = _displacements(scene, action, reps=3)
    assert np.all((TURN_DEG[0] <= sign * d[:, 2]) & (sign * d[:, 2] <= TURN_DEG[1])), d
    assert np.all(np.hypot(d[:, 0], d[:, 1]) <= TURN_MAX_TRANSLATION), d


@pytest.mark.parametrize("action", range(4), ids=ACTION_NAMES)
def test_pause_ends_at_rest_in_neutral_stance(scene, action) -> None:
    """After the 0.4 s pause both soles are flat on the floor and the robot is still: actions do not depend on history."""
    data = mujoco.MjData(scene)
    mujoco.mj_resetDataKeyframe(scene, data, scene.key("home").id)
    _step_macro(scene, data, macro_ctrl(scene, (action + 1) % 4))
    _step_macro(scene, data, macro_ctrl(scene, action))
    assert np.abs(data.qvel).max() < 0.05
    floor = scene.geom("floor").id
    for foot in ("l_foot", "r_foot"):
        body = scene.body(foot).id
        touching = [
            c
            for c in data.contact[: data.ncon]
            if floor in (c.geom1, c.geom2) and body in (scene.geom_bodyid[c.geom1], scene.geom_bodyid[c.geom2])
        ]
        assert len(touching) == 4, f"{foot}: a flat box sole has 4 floor contacts, got {len(touching)}"
    joints = data.qpos[7:]  # everything after the free joint
    assert np.abs(joints).max() < 0.02


def test_100_random_actions_without_a_fall() -> None:
    result = calibrate.random_sequence(100, seed=1)
    assert result["n_actions"] == 100
    assert result["falls"] == 0, result


@pytest.mark.slow
def test_1000_random_actions_without_a_fall() -> None:
    n = 200 if SMALL else 1000
    result = calibrate.random_sequence(n, seed=2)
    assert (result["n_actions"], result["falls"]) == (n, 0), result


def test_random_sequence_is_seeded() -> None:
    a, b = calibrate.random_sequence(3, seed=5), calibrate.random_sequence(3, seed=5)
    assert a["max_tilt_deg"] == b["max_tilt_deg"]
    np.testing.assert_array_equal(a["actions"], b["actions"])


def test_walking_forward_pushes_a_ball() -> None:
    """Dribbling is walking into the ball: a 6.5 cm, 57 g ball 10 cm ahead of the trunk moves forward > 5 cm."""
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    ball = spec.worldbody.add_body(name="ball", pos=[0.10, 0.0, 0.0325])
    ball.add_freejoint(name="ball_root")
    ball.add_geom(
        name="ball",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.0325, 0, 0],
        mass=0.057,
        condim=6,
        friction=[0.8, 0.005, 0.002],
        priority=1,
    )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    ball_id = model.body("ball").id
    mujoco.mj_forward(model, data)
    x0 = data.xpos[ball_id, 0]
    assert _step_macro(model, data, macro_ctrl(model, 0)) < 45.0
    assert data.xpos[ball_id, 0] - x0 > 0.05
    assert abs(data.xpos[ball_id, 2] - 0.0325) < 0.01, "the ball stays on the floor"


# -- calibration helpers ------------------------------------------------------------------------------------------------
def test_measure_primitives_is_seeded_and_shaped() -> None:
    a = calibrate.measure_primitives(2, seed=3)
    b = calibrate.measure_primitives(2, seed=3)
    assert list(a["primitives"]) == list(ACTION_NAMES)
    assert a["falls"] == 0 and a["timestep"] == pytest.approx(0.005)
    for name in ACTION_NAMES:
        assert a["primitives"][name]["samples"].shape == (2, 3)
        np.testing.assert_array_equal(a["primitives"][name]["samples"], b["primitives"][name]["samples"])
    assert a["primitives"]["walk_forward"]["mean"][0] > 5.0  # cm
    assert a["primitives"]["turn_right"]["mean"][2] < -10.0  # deg


def test_write_readme_table_replaces_only_between_markers(tmp_path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{calibrate.TABLE_BEGIN}\nold\n{calibrate.TABLE_END}\noutro\n")
    calibrate.write_readme_table("| new |", readme)
    assert readme.read_text() == f"intro\n{calibrate.TABLE_BEGIN}\n| new |\n{calibrate.TABLE_END}\noutro\n"
    assert [p.name for p in tmp_path.iterdir()] == ["README.md"]  # no temporary file left behind
    readme.write_text("no markers here\n")
    with pytest.raises(ValueError, match="markers"):
        calibrate.write_readme_table("| new |", readme)


def test_calibrate_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="n must"):
        calibrate.measure_primitives(0)
    with pytest.raises(ValueError, match="timestep"):
        calibrate.load_model(timestep=-0.001)


def test_calibrate_command_refuses_a_bad_timestep_in_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        calibrate.main(["--n", "1", "--timestep", "-1"])
    assert exc.value.code == 2
    assert "python -m tasks.calibrate: error: argument --timestep: expected a number in [0.0001, 0.02], got '-1'" in \
        capsys.readouterr().err


def test_the_learner_times_a_macro_action_as_the_gait_does() -> None:
    # imitq never imports tasks, so it keeps its own copy (the robot's executor takes tasks.actions' declaration).
    from imitq.envs import MACRO_ACTION_S

    assert MACRO_ACTION_S == MACRO_DURATION
