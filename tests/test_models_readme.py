"""The model READMEs' numbers against the compiled MJCF: a README figure that disagrees with the XML fails here.

Each test reads a figure from the README text (a table cell or a sentence) and the same quantity from the compiled
model; nothing is hard-coded but the map from README rows to model elements. The README and the XML are read from the
same checkout (`models/` beside `tests/`), and a figure printed with n decimals is compared to within half a unit of
its last digit. The XML is the truth: when a test fails, fix the README (or revert the unintended change to the XML).
"""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

MODELS = Path(__file__).resolve().parents[1] / "models"
ROBOT_README = MODELS / "robosapien" / "README.md"
FIELD_README = MODELS / "field" / "README.md"
XMLS = ["robosapien/robosapien.xml", "robosapien/scene.xml", "scene.xml", "field/field.xml"]


def _text(path: Path) -> str:
    """The file with each run of whitespace as one space, so a phrase may wrap across lines."""
    return re.sub(r"\s+", " ", path.read_text())


def _table(path: Path, first_header: str) -> dict[str, list[str]]:
    """The markdown table whose header starts with `first_header`: first cell -> the other cells."""
    rows: dict[str, list[str]] = {}
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"| {first_header} |"))
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    assert rows, f"no rows in the table {first_header!r} of {path}"
    return rows


NUMBER = r"(-?\d+(?:\.\d+)?(?:e-?\d+)?)"  # a figure as the READMEs print it; "#" in a pattern below stands for one


def _find(pattern: str, text: str) -> re.Match | None:
    return re.search(pattern.replace("#", NUMBER), text)


def _search(pattern: str, text: str) -> re.Match:
    match = _find(pattern, text)
    assert match, f"README phrase not found: {pattern!r}"
    return match


def _close(value: float, figure: str, scale: float = 1.0) -> None:
    """`value` (SI) equals the README's `figure` (in units of `scale`) to the figure's printed precision."""
    figure = figure.replace("−", "-").replace("*", "")
    mantissa = figure.lower().split("e")[0]
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    exponent = int(figure.lower().split("e")[1]) if "e" in figure.lower() else 0
    tol = 0.5 * 10.0 ** (exponent - decimals) * scale
    assert abs(value - float(figure) * scale) < tol, f"model {value!r} != README {figure} (x {scale})"


@pytest.fixture(scope="module")
def robot() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_path(str(MODELS / "robosapien" / "robosapien.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.fixture(scope="module")
def field() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MODELS / "field" / "field.xml"))


@pytest.mark.parametrize("rel", XMLS)
def test_models_load_from_any_working_directory(rel, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    model = mujoco.MjModel.from_xml_path(str(MODELS / rel))
    if rel != "field/field.xml":  # every scene includes the robot, whose option block it inherits
        assert model.body("trunk").id > 0 and model.key("home").id == 0
        assert model.opt.timestep == mujoco.MjModel.from_xml_path(str(MODELS / XMLS[0])).opt.timestep


# -- models/robosapien/README.md --------------------------------------------------------------------------------------
def _joints(cell: str) -> list[str]:
    name = cell.split()[0]
    return [f"{side}_{name[4:]}" for side in "lr"] if name.startswith("l/r_") else [name]


def test_joint_table_matches_the_model(robot) -> None:
    model, _ = robot
    rows = _table(ROBOT_README, "joint")
    listed = [j for cell in rows for j in _joints(cell)]
    hinges = [model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert sorted(listed) == sorted(hinges)
    actuated = {model.joint(model.actuator_trnid[i, 0]).name: i for i in range(model.nu)}
    for cell, (axis, rng, kp, kv, force, damping, armature) in rows.items():
        for joint in _joints(cell):
            j = model.joint(joint).id
            np.testing.assert_array_equal(model.jnt_axis[j], np.eye(3)["xyz".index(axis)], err_msg=joint)
            _close(model.jnt_range[j, 1], rng.lstrip("±"))
            assert model.jnt_range[j, 0] == -model.jnt_range[j, 1], joint
            dof = model.jnt_dofadr[j]
            _close(model.dof_damping[dof], damping)
            _close(model.dof_armature[dof], armature)
            if kp.startswith("—"):  # passive: no actuator, held by an equality whose solref the cell gives
                assert joint not in actuated
                eq = [e for e in range(model.neq) if model.eq_obj1id[e] == j or model.eq_obj2id[e] == j]
                assert len(eq) == 1, joint
                ref = _search(r"solref # #", kp)
                _close(model.eq_solref[eq[0], 0], ref[1])
                _close(model.eq_solref[eq[0], 1], ref[2])
                continue
            a = actuated[joint]
            assert model.actuator(a).name == f"{joint}_act"
            _close(model.actuator_gainprm[a, 0], kp)
            _close(-model.actuator_biasprm[a, 2], kv)
            _close(model.actuator_forcerange[a, 1], force.lstrip("±"))
            assert model.actuator_forcerange[a, 0] == -model.actuator_forcerange[a, 1]
            np.testing.assert_array_equal(model.actuator_ctrlrange[a], model.jnt_range[j])  # inheritrange
            assert model.actuator_gear[a, 0] == 1.0  # "with gear 1"


# README part -> bodies; the geometry is that of the body's collision geom (the pelvis: its visual box).
PARTS = {"trunk": ["trunk"], "head": ["head"], "arms (each)": ["l_arm", "r_arm"], "pelvis": ["pelvis"],
         "legs (each)": ["l_leg", "r_leg"], "feet (each)": ["l_foot", "r_foot"]}


def _geom(model: mujoco.MjModel, body: str) -> int:
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(body).id]
    collision = [g for g in geoms if model.geom_group[g] == 3]
    return (collision or [g for g in geoms if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX])[0]


def test_dimension_and_mass_table_matches_the_model(robot) -> None:
    model, data = robot
    rows = _table(ROBOT_README, "part")
    assert set(rows) == set(PARTS) | {"**total**"}
    for part, bodies in PARTS.items():
        geometry, mass, where, _ = rows[part]
        geometry = geometry.replace("*", "")
        for body in bodies:
            b, g = model.body(body).id, _geom(model, body)
            _close(model.body_mass[b], mass)
            if box := _find(r"box # x # x # cm", geometry):
                assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX, body
                for size, figure in zip(2 * model.geom_size[g], box.groups(), strict=True):
                    _close(size, figure, 0.01)
            if radius := _find(r"capsule r # cm", geometry):
                assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE, body
                _close(model.geom_size[g, 0], radius[1], 0.01)
            if length := _find(r"# cm between the cap centres", geometry):
                _close(2 * model.geom_size[g, 1], length[1], 0.01)
            _close(data.xpos[b, 2], _search(r"z = # cm", where)[1], 0.01)  # the body's origin: its joint
            if ahead := _find(r"centre # cm ahead of the ankle", geometry):
                _close(model.geom_pos[g, 0], ahead[1], 0.01)
            if leg := _find(r"hip to ankle # cm", geometry):
                foot = model.body(body.replace("_leg", "_foot"))
                assert foot.parentid[0] == b
                _close(-foot.pos[2], leg[1], 0.01)
            if y := _find(r"y = ±# cm", where):
                _close(abs(data.xpos[b, 1]), y[1], 0.01)
    _, mass, where, _ = rows["**total**"]
    trunk = model.body("trunk").id
    _close(model.body_subtreemass[trunk], mass)
    _close(data.subtree_com[trunk, 2], _search(r"centre of mass at z = # cm", where)[1], 0.01)
    top = _search(r"top at \**# cm", rows["head"][2])[1]
    g = _geom(model, "head")
    _close(data.geom_xpos[g, 2] + model.geom_size[g, 2], top, 0.01)


def test_pelvis_inertia_matches_the_readme(robot) -> None:
    model, _ = robot
    text = _text(ROBOT_README)
    diag = _search(r"`diaginertia` #, #, # kg m²", text).groups()
    pelvis = model.body("pelvis").id
    for value, figure in zip(model.body_inertia[pelvis], diag, strict=True):
        _close(value, figure)
    # ... and the solid box it was rounded up from, with the visual box's size and the body's mass.
    box = _search(r"a solid # x # x # cm box of # kg \(#, #, #\)",
                  text).groups()
    size = 2 * model.geom_size[_geom(model, "pelvis")]
    for s, figure in zip(size, box[:3], strict=True):
        _close(s, figure, 0.01)
    _close(model.body_mass[pelvis], box[3])
    solid = model.body_mass[pelvis] / 12 * (size @ size - size**2)
    for value, figure, explicit in zip(solid, box[4:], model.body_inertia[pelvis], strict=True):
        _close(value, figure)
        assert value <= explicit, "rounded up"


def test_option_block_matches_the_readme(robot) -> None:
    model, _ = robot
    option = _search(r'<option timestep="#" integrator="(\w+)"/>', _text(ROBOT_README))
    assert model.opt.timestep == float(option[1])
    assert model.opt.integrator == getattr(mujoco.mjtIntegrator, f"mjINT_{option[2].upper()}")


def test_friction_and_contact_softness_match_the_readme(robot) -> None:
    model, _ = robot
    text = _text(ROBOT_README)
    friction = _search(r"Friction: sliding #, torsional #, rolling # on every robot geom", text)
    soft = _search(r"default solref # # and solimp # # #", text)
    scene = mujoco.MjModel.from_xml_path(str(MODELS / "robosapien" / "scene.xml"))
    collision = [g for g in range(model.ngeom) if model.geom_group[g] == 3]
    assert collision
    for m, g in [(model, g) for g in collision] + [(scene, scene.geom("floor").id)]:
        for value, figure in zip(m.geom_friction[g], friction.groups(), strict=True):
            _close(value, figure)
    for g in collision:
        for value, figure in zip(np.r_[model.geom_solref[g], model.geom_solimp[g, :3]], soft.groups(), strict=True):
            _close(value, figure)


def test_actuator_count_and_camera_match_the_readme(robot) -> None:
    model, data = robot
    text = _text(ROBOT_README)
    assert model.nu == int(_search(r"Actuated: (\d+) position servos", text)[1])
    cam = model.camera("head_cam").id
    trunk = model.body("trunk").id
    _close(data.cam_xpos[cam, 0] - data.xpos[trunk, 0], _search(r"\*\*mount\*\*: # cm ahead", text)[1], 0.01)
    _close(data.cam_xpos[cam, 2], _search(r"\*\*# cm\*\* above the floor", text)[1], 0.01)
    look = -data.cam_xmat[cam].reshape(3, 3)[:, 2]  # a MuJoCo camera looks along its -z axis
    _close(np.degrees(np.arcsin(-look[2])), _search(r"\*\*tilt\*\*: \*\*#° below horizontal", text)[1])
    _close(model.cam_fovy[cam], _search(r"\*\*lens\*\*: \*\*#°\*\* between the top and bottom", text)[1])
    dist = _search(r"k1 = #, k2 = #, p1 = p2 = (0)", text).groups()
    np.testing.assert_array_equal(model.numeric("head_cam_dist").data, [float(dist[0]), float(dist[1]), 0.0, 0.0])


# -- models/field/README.md -------------------------------------------------------------------------------------------
def _numbers(cell: str) -> list[str]:
    return re.findall(NUMBER, cell)


def test_field_table_matches_the_model(field) -> None:
    m = field
    rows = {k: v[0] for k, v in _table(FIELD_README, "parameter").items()}

    def row(name: str) -> list[str]:  # the numbers in the default column of the row `name` (or `name (...)` etc.)
        (key,) = [name] if name in rows else [k for k in rows if k.startswith(f"{name} ")]
        return _numbers(rows[key])

    length, width = row("field length")
    _close(m.geom("line_goal_opponent").pos[0], length, 0.5)
    _close(-m.geom("line_goal_own").pos[0], length, 0.5)
    _close(m.geom("line_left").pos[1], width, 0.5)
    _close(-m.geom("line_right").pos[1], width, 0.5)
    (margin,) = row("carpet margin")
    _close(m.geom("carpet").size[0] - m.geom("line_goal_opponent").pos[0], margin)
    _close(m.geom("carpet").size[1] - m.geom("line_left").pos[1], margin)
    (line,) = row("line width")
    _close(2 * m.geom("line_left").size[1], line)
    _close(2 * m.geom("line_centre").size[0], line)
    (radius,) = row("centre circle radius")
    _close(np.mean([m.geom("centre_circle").size[0], m.geom("centre_circle_inner").size[0]]), radius)
    goal_width, depth, height = row("goal width")
    (post_radius,) = row("post radius")
    thickness, half = row("nets")[:2]
    for goal, side in (("opponent_goal", 1), ("own_goal", -1)):
        left, right = m.site(f"{goal}_left_post").pos, m.site(f"{goal}_right_post").pos
        _close(abs(left[1] - right[1]), goal_width)
        post = m.geom(f"{goal}_left_post")
        _close(post.size[0], post_radius)
        _close(2 * post.size[1], height)
        back = m.geom(f"{goal}_net_back")
        _close(side * (back.pos[0] - left[0]) - back.size[0], depth)  # goal line to the back net's inner face
        for net in ("net_back", "net_left", "net_right", "net_top"):
            size = m.geom(f"{goal}_{net}").size
            _close(2 * size.min(), thickness, 0.01)
            _close(size.min(), half, 0.01)
        for net in ("net_left", "net_right"):
            g = m.geom(f"{goal}_{net}")
            _close(abs(g.pos[1]) - g.size[1], goal_width, 0.5)  # inner face on the post centres' line
    posts = [m.geom(f"{goal}_{part}").id for goal in ("opponent_goal", "own_goal")
             for part in ("left_post", "right_post", "crossbar", "net_back", "net_left", "net_right", "net_top")]
    for g in posts:
        for value, figure in zip(m.geom_friction[g], row("post and net friction"), strict=True):
            _close(value, figure)
    solref = row("net contact softness")
    for g in posts:
        net = m.geom(g).name.split("_goal_")[1].startswith("net")
        expected = solref[:2] if net else row("post contact softness")[:2]
        for value, figure in zip(m.geom_solref[g], expected, strict=True):
            _close(value, figure)
    carpet = m.geom("carpet")
    _close(carpet.friction[0], row("carpet sliding friction")[0])
    for value, figure in zip(carpet.friction[1:], row("carpet torsional,")[:2], strict=True):
        _close(value, figure)

    ball = m.geom("ball")
    diameter, grams = row("ball")[:2]
    _close(2 * ball.size[0], diameter, 0.01)
    _close(m.body("ball").mass[0], grams, 0.001)
    for value, figure in zip(ball.friction, row("ball friction"), strict=True):
        _close(value, figure)
    dofs = slice(m.joint("ball_root").dofadr[0], m.joint("ball_root").dofadr[0] + 6)
    for value in m.dof_damping[dofs]:
        _close(value, row("ball damping")[0])
    condim, priority = row("ball contact")
    assert (ball.condim[0], ball.priority[0]) == (int(condim), int(priority))
    for value, figure in zip(np.r_[ball.solref, ball.solimp[:3]], row("ball contact softness"), strict=True):
        _close(value, figure)
    _close(m.body("ball").inertia[0], row("ball inertia")[-1])  # after the "2/5" of "2/5 m r²"
    assert m.body("ball").inertia[0] == pytest.approx(0.4 * m.body("ball").mass[0] * ball.size[0] ** 2)
    start = row("ball start position")
    _close(m.body("ball").pos[0], start[0])
    _close(m.body("ball").pos[1], start[1])
    assert m.body("ball").pos[2] == ball.size[0]


def test_the_goals_have_no_mass_and_the_scene_weighs_the_robot_and_the_ball(field) -> None:
    for goal in ("opponent_goal", "own_goal"):
        assert field.body(goal).mass[0] == 0 and field.body(goal).inertia.max() == 0, goal
    scene = mujoco.MjModel.from_xml_path(str(MODELS / "scene.xml"))
    (total,) = _search(r"the scene's total mass \d+ kg instead of # kg", _text(FIELD_README)).groups()
    _close(mujoco.mj_getTotalmass(scene), total)
    _close(mujoco.mj_getTotalmass(scene), f"{scene.body('trunk').subtreemass[0] + scene.body('ball').mass[0]:.3f}")


@pytest.mark.parametrize("folder, describes", [("robosapien", "RoboSapien toy"), ("field", "KidSize-era pitch")])
def test_each_model_ships_its_readme_changelog_and_licence(folder, describes) -> None:
    for name in ("README.md", "CHANGELOG.md", "LICENSE"):
        assert (MODELS / folder / name).stat().st_size > 0, f"models/{folder}/{name}"
    licence = _text(MODELS / folder / "LICENSE")
    assert "Apache License, Version 2.0" in licence and describes in licence  # the licence of this model, not a copy
