"""The world model's odometry from the robot's own calibration: the table, the file, make_robot_env, imitq's flag,
and the closed loop of a robot that walks farther and turns more than the model (benchmarks/bench_hw_odometry.py)."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from robosapien_io import atomic  # noqa: E402
from tasks.hardware import make_robot_env  # noqa: E402
from tasks.hardware.calibrate import build_calibration, load_odometry, odometry_from_calibration  # noqa: E402
from tasks.hardware.errors import CalibrationError, ConfigError  # noqa: E402
from tasks.perception.world_model import PRIMITIVE_ODOMETRY, WorldModel  # noqa: E402
from tests.conftest import SMALL  # noqa: E402
from tests.test_hw_camera_chain import _head_camera_episodes  # noqa: E402

FAST_ROBOT = {"stride_forward": 0.12, "stride_backward": 0.08, "turn": 0.085}  # 19 cm, 41 deg (the benchmark's `fast`)


def _document(forward=(0.20, 0.01, 10.0), turn_deg=45.0) -> dict:
    """A calibration of two samples per primitive: forward (dx, dy, dyaw deg) +- 1 cm, the turns +-turn_deg."""
    def two(dx, dy, dyaw, ddx=0.01, ddyaw=1.0):
        return [{"dx": dx - ddx, "dy": dy, "dyaw": dyaw - ddyaw}, {"dx": dx + ddx, "dy": dy, "dyaw": dyaw + ddyaw}]

    return build_calibration({"walk_forward": two(*forward), "walk_backward": two(-0.1, 0.0, 0.0),
                              "turn_right": two(0.0, 0.0, -turn_deg), "turn_left": two(0.0, 0.0, turn_deg)})


def test_the_calibration_is_the_table_in_metres_and_radians_in_action_order():
    table = odometry_from_calibration(_document())
    assert sorted(table) == [0, 1, 2, 3]
    (mean, sd), (mean_left, _) = table[0], table[3]
    np.testing.assert_allclose(mean, (0.20, 0.01, math.radians(10.0)))
    np.testing.assert_allclose(sd, (0.01 * math.sqrt(2), 0.0, math.radians(math.sqrt(2))))  # two samples' spread
    assert mean_left[2] == pytest.approx(math.radians(45.0)) and table[2][0][2] == pytest.approx(math.radians(-45.0))


def test_the_world_model_predicts_with_the_robots_table():
    table = odometry_from_calibration(_document())
    own, model = WorldModel(odometry=table), WorldModel()
    for wm in (own, model):
        wm.reset(robot_pose=(-0.6, 0.0, 0.0))
        wm.predict(0)
        wm.predict(3)
    np.testing.assert_allclose(own.pose, (-0.6 + 0.20, 0.01, math.radians(55.0)), atol=1e-12)
    assert model.pose[2] == pytest.approx(PRIMITIVE_ODOMETRY[0][0][2] + PRIMITIVE_ODOMETRY[3][0][2])  # the model's
    assert own.pose_cov[0, 0] > model.pose_cov[0, 0]  # 1.4 cm of spread against the model's floor of 1 cm
    bad = dict(table)
    del bad[2]
    with pytest.raises(ValueError, match=r"the actions \[0, 1, 2, 3\]"):
        WorldModel(odometry=bad)
    with pytest.raises(ValueError, match=r"odometry\[1\]"):
        WorldModel(odometry={**table, 1: ((0.1, 0.0, 0.0), (-0.01, 0.0, 0.0))})


def test_a_bad_calibration_file_is_one_line_naming_it(tmp_path):
    with pytest.raises(CalibrationError, match="calib.json: calibration file not found"):
        load_odometry(tmp_path / "calib.json")
    doc = _document()
    doc["primitives"]["turn_left"]["std"]["dyaw"] = -1.0
    path = atomic.write_json(tmp_path / "neg.json", doc)
    with pytest.raises(CalibrationError, match=r"neg.json: primitives.turn_left.std: a spread must be >= 0"):
        load_odometry(path)


def test_make_robot_env_refuses_an_odometry_nothing_would_use_or_cannot_read(tmp_path):
    path = atomic.write_json(tmp_path / "calib.json", _document())
    with pytest.raises(ConfigError, match="odometry: it is the motion model of the world model"):
        make_robot_env("dry:", odometry=path)  # no head camera: no world model to give it to
    with pytest.raises(ConfigError, match="odometry: it is the motion model of the world model"):
        make_robot_env(f"serial://{tmp_path}/ttyNOPE", odometry=path)  # bad input before the missing device
    with pytest.raises(ConfigError, match="calibration file not found"):
        make_robot_env("dry:", odometry=tmp_path / "none.json")


def test_imitq_takes_the_odometry_where_a_world_model_uses_it(tmp_path):
    imitq = [sys.executable, "-c", "import sys; from imitq.cli import main; sys.exit(main())"]
    sim = subprocess.run(imitq + ["evaluate", "--policy", "handcoded", "--odometry", "calib.json"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert sim.returncode == 2 and sim.stderr.strip() == ("imitq: error: --odometry is the world model's motion model: "
                                                          "in the simulation it needs --perception camera (or a noise "
                                                          "variation)")
    robot = subprocess.run(imitq + ["evaluate", "--policy", "handcoded", "--robot", f"serial://{tmp_path}/ttyNOPE",
                                    "--odometry", "calib.json"], cwd=tmp_path, capture_output=True, text=True)
    assert robot.returncode == 2 and robot.stderr.strip() == (  # before the missing device: bad input first
        "imitq: error: --odometry is the motion model of the head camera's world model: with --robot it needs "
        "--perception camera:DEVICE?calib=FILE"), robot.stderr


def test_imitq_notes_a_fitted_gait_whose_world_model_predicts_the_models_primitives(tmp_path, capsys):
    from imitq.cli import main

    gait = atomic.write_json(tmp_path / "gait.json", FAST_ROBOT)
    calib = atomic.write_json(tmp_path / "calib.json", _document())
    note = "imitq: note: --gait without --odometry: the world model predicts the model's own primitives"
    cases = {"camera": (["--perception", "camera"], True), "both": (["--perception", "camera", "--odometry", str(calib)],
             False), "truth": ([], False)}  # a 0-trial run: the options are read, nothing is played
    for name, (extra, noted) in cases.items():
        assert main(["-q", "train", "--setup", "i", "--trials", "0", "--gait", str(gait), "--out", str(tmp_path / name),
                     *extra]) == 0
        assert (note in capsys.readouterr().err) == noted, name


@pytest.mark.slow
def test_a_robot_that_walks_farther_is_believed_where_it_is_with_its_own_calibration(tmp_path):
    """Closed loop: the emulated robot walks 19 cm and turns 41 deg a primitive against the model's 12.6 cm and 32 deg.
    With its calibration (five samples a primitive, as `calibrate` takes them) the belief follows it; with the model's
    table the belief lags each action and only the posts and lines pull it back."""
    from tasks.calibrate import calibration_document
    from tasks.gait import GaitParams

    positions = (4,) if SMALL else (0, 4, 8)
    calib = atomic.write_json(tmp_path / "calib.json", calibration_document(GaitParams(**FAST_ROBOT), repeats=5))
    own = _head_camera_episodes(tmp_path / "own", positions, gait=FAST_ROBOT, odometry=calib)
    model = _head_camera_episodes(tmp_path / "model", positions, gait=FAST_ROBOT)
    print(f"fast robot, positions {positions}: {own.truth} in {own.durations} s with its calibration, {model.truth} in "
          f"{model.durations} s with the model's table; belief error median {100 * np.median(own.errors):.1f} / "
          f"{100 * np.median(model.errors):.1f} cm")
    assert own.truth == ["success"] * len(positions)
    # What the belief buys: the robot plays no worse (as many goals, no slower) than on the model's table.
    assert own.truth.count("success") >= model.truth.count("success") and sum(own.durations) <= sum(model.durations)
    assert np.median(own.errors) < 0.5 * np.median(model.errors) and np.median(own.errors) < 0.02


def test_the_simulation_records_and_uses_the_odometry_of_a_calibration_file(tmp_path):
    """`--odometry FILE` in the simulation: resolved to plain data (a run's config.json records the table, not the
    path), which the task's world model predicts with; refused where the task keeps no world model."""
    import json

    import tasks
    from imitq.cli_world import WorldError, sim_env_options

    path = atomic.write_json(tmp_path / "calib.json", _document())
    opts = sim_env_options("camera", None, None, None, str(path))
    assert json.loads(json.dumps(opts)) == opts and set(opts) == {"perception", "odometry"}
    env = tasks.load("scoring_test", seed=0, **opts)
    env.reset()
    want = odometry_from_calibration(_document())
    for action, (mean, sd) in want.items():
        np.testing.assert_allclose(env.task.world_model.odometry[action][0], mean)
        np.testing.assert_allclose(env.task.world_model.odometry[action][1], sd)
    env.close()
    with pytest.raises(WorldError, match="needs --perception camera"):
        sim_env_options(None, None, None, None, str(path))
    with pytest.raises(WorldError, match="--odometry: .*none.json: calibration file not found"):
        sim_env_options("camera", None, None, None, str(tmp_path / "none.json"))
    with pytest.raises(ValueError, match="odometry is the world model's motion model"):
        tasks.load("scoring_test", odometry=opts["odometry"])
