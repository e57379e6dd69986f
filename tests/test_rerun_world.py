"""tasks.rerun_world: static geometry, body poses and series, read back from the .rrd files it writes."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from dm_control import mujoco as dm_mujoco
from rerun.chunk import RrdReader

from tasks import rerun_world
from tasks.rerun_geometry import layout
from tasks.rerun_world import WorldLogger, record_episode
from tasks.state import STATE_NAMES
from tests.rrd_helpers import assert_views_show_data, private_home, read, view_queries  # noqa: F401 (fixture)

# A small robot in the project's conventions (trunk with a free joint, visual/collision classes, a head camera, the
# standing keyframe `home` the camera's extrinsics refer to), a static goal whose only geoms are collision geoms, a
# plane and a ball: every geom type the scene uses.
XML = """
<mujoco model="rerun_test">
  <option timestep="0.005"/>
  <default>
    <default class="robosapien">
      <default class="visual"><geom contype="0" conaffinity="0" group="2"/></default>
      <default class="collision"><geom group="3"/></default>
    </default>
  </default>
  <asset><material name="green" rgba="0.1 0.6 0.2 1"/></asset>
  <worldbody>
    <geom name="carpet" type="plane" size="3 2.25 0.05" material="green"/>
    <geom name="line" type="box" pos="0 1.5 0.0005" size="2.25 0.025 0.0005" contype="0" conaffinity="0" group="2"/>
    <body name="goal" pos="2.25 0 0">
      <geom name="post" type="cylinder" pos="0 0.75 0.45" size="0.04 0.45" group="3"/>
      <geom name="bar" type="cylinder" pos="0 0 0.9" zaxis="0 1 0" size="0.04 0.75" group="3"/>
    </body>
    <body name="trunk" pos="0 0 0.3" childclass="robosapien">
      <freejoint name="root"/>
      <geom class="visual" name="trunk_vis" type="box" size="0.05 0.08 0.08" rgba="0.8 0.8 0.8 1"/>
      <geom class="collision" name="trunk_col" type="box" size="0.05 0.08 0.08"/>
      <body name="head" pos="0 0 0.1">
        <geom class="visual" name="head_vis" type="sphere" size="0.04"/>
        <geom class="visual" name="eye" type="ellipsoid" pos="0.04 0 0" size="0.01 0.02 0.01"/>
        <camera name="head_cam" pos="0.04 0 0" xyaxes="0 -1 0 0.5 0 1" fovy="60"/>
      </body>
      <body name="l_leg" pos="0 0.04 -0.08">
        <joint name="l_hip" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom class="visual" name="l_thigh" type="capsule" fromto="0 0 0 0 0 -0.15" size="0.02"/>
        <geom class="collision" name="l_thigh_col" type="capsule" fromto="0 0 0 0 0 -0.15" size="0.02"/>
        <body name="l_foot" pos="0 0 -0.17">
          <geom class="collision" name="l_foot_col" type="box" size="0.06 0.035 0.01"/>
        </body>
      </body>
      <body name="r_leg" pos="0 -0.04 -0.08">
        <joint name="r_hip" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom class="visual" name="r_thigh" type="cylinder" fromto="0 0 0 0 0 -0.15" size="0.02"/>
        <body name="r_foot" pos="0 0 -0.17"><geom name="r_foot_col" type="box" size="0.06 0.035 0.01"/></body>
      </body>
    </body>
    <body name="ball" pos="0.3 0 0.0325">
      <freejoint name="ball_root"/>
      <geom name="ball" type="sphere" size="0.0325" mass="0.057" rgba="1 0.45 0 1"/>
    </body>
  </worldbody>
  <keyframe><key name="home"/></keyframe>
  <actuator>
    <position name="l_hip_act" joint="l_hip" kp="5"/>
    <position name="r_hip_act" joint="r_hip" kp="5"/>
  </actuator>
</mujoco>
"""
MACRO = 3.6
RATE = 50.0
# rerun reports bad arguments as warnings and logs nothing: make them fail the tests.
pytestmark = pytest.mark.filterwarnings("error::rerun.error_utils.RerunWarning")


class FakeTask:
    def __init__(self) -> None:
        self.last_trajectory: dict[str, np.ndarray] = {}
        self.outcome: str | None = None


class FakeEnv:
    """dm_control-like env: `.physics` and `.task.last_trajectory` (qpos at 50 Hz over each 3.6 s macro action).

    It also keeps the live simulation's ball and trunk positions at each sampled time, read from qpos as it runs, for
    the tests to compare with what was logged.
    """

    def __init__(self, seed: int = 0) -> None:
        self.physics = dm_mujoco.Physics.from_xml_string(XML)
        self.task = FakeTask()
        self.rng = np.random.default_rng(seed)
        m = self.physics.model.ptr
        self.ball_adr = int(m.jnt_qposadr[m.joint("ball_root").id])
        self.root_adr = int(m.jnt_qposadr[m.joint("root").id])
        self.ball_dof = int(m.jnt_dofadr[m.joint("ball_root").id])
        self.truth: list[tuple[float, np.ndarray, np.ndarray]] = []  # (episode time, ball xyz, trunk xyz)

    def _record_truth(self) -> None:
        d = self.physics.data.ptr
        self.truth.append((float(d.time), d.qpos[self.ball_adr:self.ball_adr + 3].copy(),
                           d.qpos[self.root_adr:self.root_adr + 3].copy()))

    def reset(self) -> None:
        self.physics.reset()
        d = self.physics.data.ptr
        d.qpos[self.ball_adr:self.ball_adr + 2] = self.rng.uniform(-1.0, 1.0, 2)
        mujoco.mj_forward(self.physics.model.ptr, d)
        self.truth = []
        self._record_truth()
        self.task.last_trajectory = {"time": np.array([d.time]), "qpos": d.qpos.copy()[None]}

    def step(self, action: int) -> float:
        m, d = self.physics.model.ptr, self.physics.data.ptr
        n = int(round(MACRO / m.opt.timestep))
        every = int(round(1.0 / (RATE * m.opt.timestep)))
        ts, qs = [d.time], [d.qpos.copy()]
        sign = 1.0 if action % 2 == 0 else -1.0
        for k in range(n):
            d.ctrl[:] = 0.5 * sign * np.sin(2.0 * np.pi * d.time)
            d.qvel[self.ball_dof] = 0.3  # keep the ball rolling along x so its pose changes
            mujoco.mj_step(m, d)
            if (k + 1) % every == 0:
                ts.append(d.time)
                qs.append(d.qpos.copy())
                self._record_truth()
        self.task.last_trajectory = {"time": np.array(ts), "qpos": np.array(qs)}
        return -1.0


# -- reading recordings back -------------------------------------------------------------------------------------------


def n_rows(chunks: list, *, static: bool) -> int:
    return sum(c.num_rows for c in chunks if c.is_static == static)


def series(chunks: list, component: str, index: str = "sim_time") -> tuple[np.ndarray, list]:
    """(index values, component values) over the temporal chunks of one entity, sorted by the index."""
    times, values = [], []
    for c in chunks:
        if c.is_static:
            continue
        rb = c.to_record_batch()
        col = rb.column(index)
        if pa.types.is_duration(col.type):
            times.append(np.asarray(col.cast(pa.int64()).to_numpy(), dtype=np.float64) * 1e-9)
        else:
            times.append(np.asarray(col.to_numpy(), dtype=np.float64))
        # Each row holds a list of instances; these entities log one instance per row.
        values += [v[0] if isinstance(v, list) and len(v) == 1 else v for v in rb.column(component).to_pylist()]
    t = np.concatenate(times) if times else np.zeros(0)
    order = np.argsort(t, kind="stable")
    return t[order], [values[i] for i in order]


def static_value(chunks: list, component: str) -> list:
    (chunk,) = [c for c in chunks if c.is_static]
    return chunk.to_record_batch().column(component).to_pylist()[0]


def open_stream(path: Path) -> rr.RecordingStream:
    rec = rr.RecordingStream("rerun_world_test", recording_id="test")
    rec.set_log_time_enabled(False)
    rec.save(path)
    return rec


def close_stream(rec: rr.RecordingStream) -> None:
    rec.flush()
    rec.disconnect()


def run_fake(path: Path, *, episodes: int = 2, steps: int = 3, rate_hz: float = 50.0, **kwargs):
    """Log `episodes` episodes of the fake env; returns the truth (episode time, ball, trunk) of each episode."""
    env = FakeEnv()
    rec = open_stream(path)
    logger = WorldLogger(rec, rate_hz=rate_hz, **kwargs)
    logger.log_static(env)
    truths, states = [], []
    for ep in range(episodes):
        env.reset()
        logger.log_reset(env, ep)
        logger.log_static(env)  # a second call must not log the geometry again
        for k in range(steps):
            reward = env.step(k % 4)
            state = np.full(len(STATE_NAMES), 10.0 * ep + k) + np.arange(len(STATE_NAMES))
            states.append(state)
            logger.log_step(env, k % 4, reward, state, {})
        logger.end_episode("success" if ep % 2 == 0 else "failure")
        truths.append(env.truth)
    logger.close()
    close_stream(rec)
    return truths, np.array(states)


# -- tests -------------------------------------------------------------------------------------------------------------


def test_static_geometry_logged_once_from_the_mjcf(tmp_path: Path) -> None:
    path = tmp_path / "ep.rrd"
    run_fake(path, episodes=2, steps=1)
    data = read(path)
    expected = {
        "world/field/carpet", "world/field/line", "world/field/goal/post", "world/field/goal/bar",
        "world/robot/trunk/trunk_vis", "world/robot/head/head_vis", "world/robot/head/eye",
        "world/robot/l_leg/l_thigh", "world/robot/l_foot/l_foot_col", "world/robot/r_leg/r_thigh",
        "world/robot/r_foot/r_foot_col", "world/ball/ball",
    }
    geometry = {e for e, chunks in data.items() if all(c.is_static for c in chunks) and e.startswith("world/")}
    assert expected <= geometry
    # Collision duplicates of visual geoms are not drawn; bodies with collision geoms only still are.
    assert "world/robot/trunk/trunk_col" not in data
    assert "world/robot/l_leg/l_thigh_col" not in data
    for entity in expected:
        assert n_rows(data[entity], static=True) == 1, entity
        assert n_rows(data[entity], static=False) == 0, entity
    model = mujoco.MjModel.from_xml_string(XML)
    box = model.geom("trunk_vis")
    np.testing.assert_allclose(static_value(data["world/robot/trunk/trunk_vis"], "Boxes3D:half_sizes"),
                               [box.size], rtol=1e-6)
    thigh = model.geom("l_thigh")
    assert static_value(data["world/robot/l_leg/l_thigh"], "Capsules3D:lengths") == pytest.approx(
        [2 * thigh.size[1]], rel=1e-6)
    # rerun's capsule runs from its origin along +z: its two end points must be the MJCF's fromto points.
    start = np.array(static_value(data["world/robot/l_leg/l_thigh"], "Capsules3D:translations")[0])
    x, y, z, w = static_value(data["world/robot/l_leg/l_thigh"], "Capsules3D:quaternions")[0]
    axis = np.zeros(3)
    mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 2 * thigh.size[1]]), np.array([w, x, y, z]))
    ends = sorted([tuple(np.round(start, 6)), tuple(np.round(start + axis, 6))])
    np.testing.assert_allclose(ends, [(0.0, 0.0, -0.15), (0.0, 0.0, 0.0)], atol=1e-6)
    np.testing.assert_allclose(static_value(data["world/ball/ball"], "Ellipsoids3D:half_sizes"), [[0.0325] * 3], rtol=1e-6)
    # The carpet's colour comes from its material.
    assert static_value(data["world/field/carpet"], "Boxes3D:colors")[0] == int.from_bytes(bytes([26, 153, 51, 255]),
                                                                                            "big")
    # The static goal body gets its pose once.
    assert n_rows(data["world/field/goal"], static=True) == 1


def test_poses_equal_the_simulation_at_the_same_times(tmp_path: Path) -> None:
    path = tmp_path / "ep.rrd"
    steps = 3
    truths, _ = run_fake(path, episodes=2, steps=steps, rate_hz=50.0)
    data = read(path)
    per_episode = 1 + steps * int(round(MACRO * RATE))
    for body in ("world/ball", "world/robot/trunk", "world/robot/head", "world/robot/l_foot"):
        assert n_rows(data[body], static=False) == 2 * per_episode, body
    t, ball = series(data["world/ball"], "Transform3D:translation")
    _, trunk = series(data["world/robot/trunk"], "Transform3D:translation")
    _, episode = series(data["world/ball"], "episode")
    ep_t, _ = series(data["world/ball"], "episode")
    assert np.all(np.diff(t) > 0), "sim_time must increase through the recording"
    assert ep_t.size == t.size
    ball, trunk = np.array(ball), np.array(trunk)
    episode = np.array(episode)
    for ep, truth in enumerate(truths):
        sel = episode == ep
        t_ep = t[sel] - t[sel][0]
        true_t = np.array([row[0] for row in truth])
        np.testing.assert_allclose(t_ep, true_t, atol=1e-6)
        np.testing.assert_allclose(ball[sel], np.array([row[1] for row in truth]), atol=1e-5)
        np.testing.assert_allclose(trunk[sel], np.array([row[2] for row in truth]), atol=1e-5)
    # The second episode starts one sample after the first ended.
    assert t[episode == 1][0] == pytest.approx(t[episode == 0][-1] + 1.0 / RATE, abs=1e-6)


def test_decimation_to_rate_hz(tmp_path: Path) -> None:
    path = tmp_path / "ep.rrd"
    run_fake(path, episodes=1, steps=2, rate_hz=25.0)
    t, _ = series(read(path)["world/robot/trunk"], "Transform3D:translation")
    assert t.size == 1 + 2 * int(round(MACRO * 25.0))
    np.testing.assert_allclose(np.diff(t), 0.04, atol=1e-6)
    # The sim_time stamps are the samples' times to the nanosecond (rerun's own float conversion truncates them).
    (chunk,) = [c for c in read(path)["world/robot/trunk"] if not c.is_static]
    ns = chunk.to_record_batch().column("sim_time").cast(pa.int64()).to_numpy()
    assert np.all(ns % 40_000_000 == 0) and ns[-1] == round(2 * MACRO * 1e9), ns[-3:]


def test_series_actions_rewards_and_state(tmp_path: Path) -> None:
    path = tmp_path / "ep.rrd"
    steps = 3
    _, states = run_fake(path, episodes=2, steps=steps)
    data = read(path)
    _, labels = series(data["action"], "TextLog:text")
    assert labels == ["walk_forward", "walk_backward", "turn_right"] * 2
    _, floating = series(data["world/robot/trunk/action_label"], "Points3D:labels")
    assert floating == labels
    # ... at one point above the trunk, logged once: the actions send their labels alone.
    label_chunks = data["world/robot/trunk/action_label"]
    assert [c.is_static for c in label_chunks if "Points3D:positions" in c.to_record_batch().schema.names] == [True]
    t_reward, rewards = series(data["reward"], "Scalars:scalars")
    assert rewards == [-1.0] * (2 * steps)
    _, returns = series(data["return"], "Scalars:scalars")
    assert returns == [-1.0, -2.0, -3.0] * 2
    for i, name in enumerate(STATE_NAMES):
        t_state, values = series(data[f"state/{name}"], "Scalars:scalars")
        np.testing.assert_allclose(values, states[:, i])
        np.testing.assert_allclose(t_state, t_reward)
    # State and reward sit at the end of each macro action; the action label at its start.
    t_label, _ = series(data["action"], "TextLog:text")
    np.testing.assert_allclose(t_reward - t_label, MACRO, atol=1e-6)
    _, action_idx = series(data["reward"], "action")
    assert [int(a) for a in action_idx] == list(range(1, 2 * steps + 1))
    _, outcomes = series(data["outcome"], "TextLog:text")
    assert outcomes == ["episode 0: success", "episode 1: failure"]


def test_head_camera_frames(tmp_path: Path) -> None:
    path = tmp_path / "cam.rrd"
    run_fake(path, episodes=1, steps=1, camera=True, camera_hz=5.0, camera_size=(64, 48))
    data = read(path)
    cam = data["world/robot/head/head_cam"]
    assert n_rows(cam, static=True) >= 1
    t, blobs = series(cam, "EncodedImage:blob")
    assert t.size == 1 + int(MACRO * 5.0)  # the reset frame, then one every 0.2 s
    assert all(len(b) > 100 for b in blobs)
    # on the `action` timeline too, as every other world entity, so the view is not empty when it is selected
    assert all("action" in c.to_record_batch().schema.names for c in cam if not c.is_static)


def test_bad_trajectory_and_env_errors(tmp_path: Path) -> None:
    env = FakeEnv()
    env.reset()
    rec = open_stream(tmp_path / "bad.rrd")
    logger = WorldLogger(rec)
    with pytest.raises(RuntimeError, match="before log_reset"):
        logger.log_step(env, 0, -1.0, np.zeros(len(STATE_NAMES)))
    logger.log_reset(env, 0)
    env.task.last_trajectory = {"time": np.zeros(3), "qpos": np.zeros((3, 2))}
    with pytest.raises(ValueError, match=r"last_trajectory\['qpos'\] has shape"):
        logger.log_step(env, 0, -1.0, np.zeros(len(STATE_NAMES)))
    env.step(0)
    with pytest.raises(ValueError, match="expected 27"):
        logger.log_step(env, 0, -1.0, np.zeros(3))
    with pytest.raises(ValueError, match="reward is None: a dm_env FIRST time step"):
        logger.log_step(env, 0, None, np.zeros(len(STATE_NAMES)))
    assert logger._n_actions == 0 and not logger._buf.labels  # a refused step buffers nothing
    with pytest.raises(TypeError, match="cannot find a MuJoCo physics"):
        logger.log_static(object())
    with pytest.raises(ValueError, match="rate_hz"):
        WorldLogger(rate_hz=0)
    close_stream(rec)
    with pytest.raises(ValueError, match="must end in .rrd"):
        record_episode(FakeEnv(), lambda s: 0, tmp_path / "x.txt")


# -- the real soccer world ------------------------------------------------------------------------------------------


def test_the_custom_loop_of_the_docs_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """docs/rerun.md's custom loop, as written: an episode recorded with its blueprint and its outcome."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "rerun.md").read_text()
    code = doc.split("For a custom loop, use the logger directly:", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "docs/rerun.md", "exec"), {})
    data = read(tmp_path / "my.rrd")
    assert len(series(data["action"], "TextLog:text", "sim_time")[1]) > 10
    assert series(data["outcome"], "TextLog:text", "sim_time")[1] == ["episode 0: success"]
    assert_views_show_data(tmp_path / "my.rrd", set(data))


def _ball_and_trunk_qpos(env) -> tuple[int, int]:
    m = env.physics.model.ptr
    return int(m.jnt_qposadr[m.joint("ball_root").id]), int(m.jnt_qposadr[m.joint("root").id])


def test_record_episode_dm_control_soccer(tmp_path: Path) -> None:
    import tasks
    env = tasks.load("scoring_test", seed=0)
    path = record_episode(env, lambda s: 0, tmp_path / "sub" / "episode.rrd", seed=0, max_actions=2)
    assert path.is_file()
    data = read(path)
    assert_views_show_data(path, set(data))
    for entity in ("world/field/carpet", "world/field/centre_circle", "world/field/opponent_goal/opponent_goal_net_back",
                   "world/field/opponent_goal/opponent_goal_left_post", "world/robot/trunk", "world/ball"):
        assert entity in data, entity
    # The trajectory of the last action, as the simulation recorded it, against the logged ball and trunk.
    traj = env.task.last_trajectory
    ball_adr, root_adr = _ball_and_trunk_qpos(env)
    t, ball = series(data["world/ball"], "Transform3D:translation")
    _, trunk = series(data["world/robot/trunk"], "Transform3D:translation")
    ball, trunk = np.array(ball), np.array(trunk)
    tail = traj["time"] > 3.6 + 1e-9
    samples = traj["time"][tail]
    idx = np.searchsorted(t, samples - 1e-7)
    keep = np.abs(t[np.clip(idx, 0, t.size - 1)] - samples) < 1e-6
    assert keep.sum() >= 0.45 * samples.size  # logged at 25 Hz from a 50 Hz trajectory
    np.testing.assert_allclose(ball[idx[keep]], traj["qpos"][tail][keep, ball_adr:ball_adr + 3], atol=1e-5)
    np.testing.assert_allclose(trunk[idx[keep]], traj["qpos"][tail][keep, root_adr:root_adr + 3], atol=1e-5)
    # The last logged pose is the simulation's current one.
    np.testing.assert_allclose(ball[-1], env.physics.ball_position(), atol=1e-5)
    assert t[-1] == pytest.approx(env.physics.data.time, abs=1e-6)
    _, states = series(data["state/ball_dist"], "Scalars:scalars")
    assert len(states) == 2


def test_an_interrupted_recording_leaves_the_earlier_file_whole(tmp_path: Path) -> None:
    import tasks
    path = record_episode(tasks.load("scoring_test", seed=0), lambda s: 0, tmp_path / "episode.rrd", seed=0,
                          max_actions=1)
    before = path.read_bytes()
    calls = []

    def operator_presses_ctrl_c(state):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return 2

    with pytest.raises(KeyboardInterrupt):
        record_episode(tasks.load("scoring_test", seed=0), operator_presses_ctrl_c, path, seed=0, max_actions=5)
    assert path.read_bytes() == before and sorted(f.name for f in tmp_path.iterdir()) == ["episode.rrd"]
    assert "world/ball" in read(path)  # still a readable recording


def test_record_episode_gymnasium(tmp_path: Path) -> None:
    import gymnasium as gym
    env = gym.make("RoboSapien/ScoringTest-v0")
    path = record_episode(env, lambda s: 2, tmp_path / "gym.rrd", seed=3, max_actions=2)
    data = read(path)
    _, labels = series(data["action"], "TextLog:text")
    assert labels == ["turn_right", "turn_right"]
    phys = env.unwrapped.physics
    _, ball = series(data["world/ball"], "Transform3D:translation")
    np.testing.assert_allclose(ball[-1], phys.ball_position(), atol=1e-5)
    _, heading = series(data["state/robot_heading"], "Scalars:scalars")
    assert heading[-1] == pytest.approx(phys.robot_pose()[2], abs=1e-9)
    env.close()


def test_layout_of_the_soccer_scene() -> None:
    from tasks.soccer import load_physics

    model = load_physics().model.ptr
    lay = layout(model)
    assert "world/ball" in lay.dynamic_paths
    assert "world/robot/trunk" in lay.dynamic_paths
    assert all(p.startswith(("world/robot/", "world/ball")) for p in lay.dynamic_paths)
    assert {"world/field", "world/field/opponent_goal", "world/field/own_goal"} <= set(lay.static_paths)


def test_command_line_records_and_renders_stills(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out, png = tmp_path / "ep.rrd", tmp_path / "ep.png"
    assert rerun_world.main(["--policy", "0", "--max-actions", "1", "--out", str(out), "--png", str(png)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    _, labels = series(read(out)["action"], "TextLog:text")
    assert labels == ["walk_forward"]
    capsys.readouterr()
    with pytest.raises(SystemExit):  # a new --out: `out` itself would be refused before the policy is looked at
        rerun_world.main(["--policy", "sometimes", "--out", str(tmp_path / "new.rrd")])
    assert "error: --policy must be handcoded, random or 0-3, got 'sometimes'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        rerun_world.main(["--policy", "0", "--out", str(tmp_path / "ep.txt")])
    assert "must end in .rrd" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # a ball slot outside the ten: the usage and one line, not a traceback
        rerun_world.main(["--position", "12", "--out", str(tmp_path / "p.rrd")])
    assert exc.value.code == 2
    assert "error: scoring_test position must be an int in [0, 10), got 12" in capsys.readouterr().err
    for cap in ("-1", "0"):  # either recorded an episode of no action: the field and no outcome
        with pytest.raises(SystemExit) as exc:
            rerun_world.main(["--max-actions", cap, "--out", str(tmp_path / "m.rrd")])
        assert exc.value.code == 2
        assert f"argument --max-actions: expected a whole number >= 1, got '{cap}'" in capsys.readouterr().err
    assert not (tmp_path / "m.rrd").exists()
    with pytest.raises(SystemExit) as exc:
        rerun_world.main(["--seed", "-1", "--out", str(tmp_path / "s.rrd")])
    assert exc.value.code == 2 and "argument --seed: expected a whole number in [0, 4294967295]" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # the task's numpy RandomState takes 32 bits: argparse's line, not numpy's
        rerun_world.main(["--seed", str(2**32), "--out", str(tmp_path / "s.rrd")])
    assert exc.value.code == 2 and "argument --seed: expected a whole number in [0, 4294967295]" in capsys.readouterr().err
    assert not (tmp_path / "s.rrd").exists()


def test_command_line_prints_the_episodes_outcome_as_recorded(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "ep.rrd"
    assert rerun_world.main(["--position", "3", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    data = read(out)
    t, (logged,) = series(data["outcome"], "TextLog:text")
    _, actions = series(data["action"], "TextLog:text")
    outcome = logged.removeprefix("episode 0: ")
    assert lines == [f"scoring_test, ball position 3, policy handcoded, seed 0: {outcome} after {len(actions)} actions "
                     f"({t[-1]:.1f} s simulated)", f"wrote {out}"]
    assert outcome in ("success", "failure", "fall", "timeout")  # an episode that ended, not one cut short
    # Cut short: said so, and one action is one action.
    assert rerun_world.main(["--policy", "0", "--max-actions", "1", "--out", str(tmp_path / "cut.rrd")]) == 0
    assert capsys.readouterr().out.splitlines()[0] == ("scoring_test, ball position 0, policy 0, seed 0: cut short by "
                                                       "--max-actions after 1 action (3.6 s simulated)")


def test_command_line_refuses_a_position_outside_the_scoring_test(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        rerun_world.main(["--task", "training", "--position", "3", "--out", str(tmp_path / "t.rrd")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "error: --position applies to --task scoring_test only, not training (see " in err
    assert "Traceback" not in err and not list(tmp_path.iterdir())


def test_command_line_refuses_abbreviated_options(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    # --pos would otherwise stand for --position (and change meaning the day another --pos... option is added).
    with pytest.raises(SystemExit) as exc:
        rerun_world.main(["--pos", "3", "--out", str(tmp_path / "a.rrd")])
    assert exc.value.code == 2 and "unrecognized arguments: --pos 3" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_command_line_refuses_an_existing_recording_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    import tasks
    out = tmp_path / "ep.rrd"
    out.write_bytes(b"RRF2 an earlier recording")

    def no_work(*args, **kwargs):
        raise AssertionError("the episode was set up although --out names an existing file")

    monkeypatch.setattr(tasks, "load", no_work)
    with pytest.raises(SystemExit) as exc:
        rerun_world.main(["--policy", "0", "--max-actions", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert f"error: --out {out} already exists and is not overwritten; choose another name or delete it\n" in err
    assert err.count("error:") == 1 and "Traceback" not in err and len(err.strip().splitlines()) == 1  # no usage
    assert out.read_bytes() == b"RRF2 an earlier recording" and sorted(f.name for f in tmp_path.iterdir()) == ["ep.rrd"]


def test_command_line_refuses_a_png_that_cannot_be_written_before_any_work(tmp_path: Path,
                                                                          capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "afile").write_text("mine")
    (tmp_path / "folder").mkdir()
    for png, why in ((tmp_path / "afile" / "p.png", "is a file, so no file can be written there"),
                     (tmp_path / "folder", "is a folder; give a file name")):
        with pytest.raises(SystemExit) as exc:
            rerun_world.main(["--policy", "0", "--max-actions", "1", "--out", str(tmp_path / "ep.rrd"), "--png", str(png)])
        err = capsys.readouterr().err
        assert exc.value.code == 2 and f"error: --png {png}: " in err and why in err, err
        assert len(err.strip().splitlines()) == 1 and not (tmp_path / "ep.rrd").exists()  # the name stays free


def test_command_line_never_writes_the_stills_over_a_recording(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """--png naming the --out file (or any .rrd) had written the PNG over the recording just made, exit 0."""
    keep = tmp_path / "keep.rrd"
    keep.write_bytes(b"RRF2 an earlier recording")
    for png in (tmp_path / "ep.rrd", keep, tmp_path / "stills.jpg"):
        with pytest.raises(SystemExit) as exc:
            rerun_world.main(["--policy", "0", "--max-actions", "1", "--out", str(tmp_path / "ep.rrd"), "--png", str(png)])
        err = capsys.readouterr().err
        assert exc.value.code == 2 and f"error: --png names the stills' PNG file, which must end in .png, got '{png}'" in err
    assert keep.read_bytes() == b"RRF2 an earlier recording" and sorted(f.name for f in tmp_path.iterdir()) == ["keep.rrd"]


def test_a_seeded_recording_of_a_dm_control_env_repeats_its_situation(tmp_path: Path) -> None:
    """seed= had reseeded the task's draws but not its scoring cycle: three calls with seed 0 recorded positions 0, 1
    and 2 of one dm_control env (0, 0, 0 of a gymnasium env)."""
    import tasks

    env = tasks.load("scoring_test", seed=5)
    positions = []
    for k in range(3):
        record_episode(env, lambda s: 0, tmp_path / f"e{k}.rrd", seed=0, max_actions=1)
        positions.append(env.task.position)
    assert positions == [0, 0, 0]


def test_episodes_recorded_under_one_name_in_two_folders_are_two_recordings(tmp_path: Path) -> None:
    """The id had been the file's name and the seed: the viewer merged unrelated episodes saved as episode.rrd."""
    def rid(path: Path) -> str:
        rerun_world.record_episode("scoring_test", lambda s: 0, path, seed=0, max_actions=1)
        (store,) = RrdReader(path).recordings()
        return store.recording_id

    a, b, again = (rid(tmp_path / d / "episode.rrd") for d in ("a", "b", "b2"))
    assert len({a, b, again}) == 3
    (tmp_path / "b" / "episode.rrd").unlink()
    assert rid(tmp_path / "b" / "episode.rrd") == b  # derived, not drawn: the same command at the same place


# runpy warns when the module was imported earlier in the same process (another test did); __main__ runs all the same
@pytest.mark.filterwarnings("ignore:'tasks.rerun_world' found in sys.modules:RuntimeWarning")
def test_an_interrupted_command_says_so_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C in `python -m tasks.rerun_world` had printed a 25-line traceback; the module's own __main__ is run."""
    import runpy
    import sys

    import tasks

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(tasks, "load", interrupted)
    monkeypatch.setattr(sys, "argv", ["rerun_world", "--out", str(tmp_path / "ep.rrd")])
    with pytest.raises(SystemExit) as exc:
        runpy.run_module("tasks.rerun_world", run_name="__main__")
    assert exc.value.code == 130
    assert capsys.readouterr().err == "python -m tasks.rerun_world: interrupted\n"
    assert not list(tmp_path.iterdir())


def test_record_episode_with_head_camera_views(tmp_path: Path) -> None:
    import tasks
    path = record_episode(tasks.load("scoring_test", seed=1), lambda s: 3, tmp_path / "cam.rrd", camera=True,
                          max_actions=1)
    data = read(path)
    t, blobs = series(data["world/robot/head/head_cam"], "EncodedImage:blob")
    assert t.size == 1 + int(MACRO * 5.0)
    assert bytes(blobs[0][:2]) == b"\xff\xd8"  # JPEG
    assert_views_show_data(path, set(data))
    assert any(origin.endswith("head_cam") for origin, _ in view_queries(path))


def test_the_logged_head_camera_image_is_the_robots_view(tmp_path: Path) -> None:
    """`head_cam` shows what the robot's perception sees (the wide-angle lens's warped frame, CameraPerception), not a
    plain pinhole render, and its Pinhole carries the lens's camera matrix."""
    import cv2

    import tasks
    from tasks.perception.sim import CameraPerception

    env = tasks.load("scoring_test", seed=0, position=2)
    path = tmp_path / "view.rrd"
    rec = open_stream(path)
    logger = WorldLogger(rec, camera=True)
    logger.log_static(env)
    env.reset()
    logger.log_reset(env, 0)
    physics = env.physics
    with CameraPerception(physics) as cp:
        want = [cp.render(physics)]  # the reset state: the first logged frame
        ts = env.step(0)
        want.append(cp.render(physics))  # the state after the action: the last one
        intr = cp.camera.intrinsics
    with mujoco.Renderer(physics.model.ptr, 240, 320) as plain:  # what was logged before: the model's pinhole
        plain.update_scene(physics.data.ptr, camera="head_cam")
        pinhole = plain.render()
    logger.log_step(env, 0, ts.reward, ts.observation["state"])
    logger.close()
    close_stream(rec)
    data = read(path)
    cam = data["world/robot/head/head_cam"]
    _, blobs = series(cam, "EncodedImage:blob")
    for blob, frame in zip((blobs[0], blobs[-1]), want, strict=True):
        assert bytes(blob) == bytes(rerun_world._jpeg(frame))  # the perception's frame, byte for byte as the JPEG encodes it
    got = cv2.cvtColor(cv2.imdecode(np.frombuffer(bytes(blobs[-1]), np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert got.shape == pinhole.shape and np.abs(got.astype(np.int16) - pinhole).mean() > 10.0  # not the pinhole's
    rb = next(c for c in cam if c.is_static and "Pinhole:image_from_camera" in c.to_record_batch().schema.names)
    k = np.asarray(rb.to_record_batch().column("Pinhole:image_from_camera").to_pylist()[0]).reshape(3, 3).T
    np.testing.assert_allclose(k, [[intr.fx, 0, intr.cx + 0.5], [0, intr.fy, intr.cy + 0.5], [0, 0, 1]], rtol=1e-6)


def test_two_seeded_recordings_hold_the_same_values(tmp_path: Path) -> None:
    """docs/rerun.md: a seeded run logs the same data; only rerun's start time and row ids tell the files apart."""
    import tasks

    def logged(name: str) -> dict[str, list]:
        path = record_episode(tasks.load("training", seed=0), lambda s: 2, tmp_path / name, seed=4, max_actions=2)
        return {entity: [chunk.to_record_batch() for chunk in chunks] for entity, chunks in read(path).items()}

    a, b = logged("a.rrd"), logged("b.rrd")
    assert len(a) > 10 and a.keys() == b.keys()
    for entity in a:
        assert len(a[entity]) == len(b[entity]), entity
        for x, y in zip(a[entity], b[entity], strict=True):
            assert x.schema.names == y.schema.names, entity
            for column in x.schema.names:
                # rerun's own bookkeeping: new row ids, and the wall-clock start time, in every recording
                if column not in ("rerun.controls.RowId", "RecordingInfo:start_time"):
                    assert x.column(column).equals(y.column(column)), (entity, column)
