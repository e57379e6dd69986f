"""`--gait FILE`: the learner's commands play in a simulation whose gait was fitted to a robot (`tasks.sim2real`), and
record it; a bad file or a real robot gets one line."""

from __future__ import annotations

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import tasks  # noqa: E402
from imitq.cli import main  # noqa: E402
from tasks.gait import GaitParams  # noqa: E402


def _walk_forward_dx(**kwargs) -> float:
    env = tasks.load("scoring_test", seed=0, **kwargs)
    env.task.select_position(0)
    env.reset()
    x0 = env.physics.robot_pose()[0]
    env.step(0)
    return float(env.physics.robot_pose()[0] - x0)


def test_a_gait_given_as_plain_data_is_the_gait_the_robot_walks():
    short = {"stride_forward": 0.045}
    assert _walk_forward_dx(gait_params=short) == _walk_forward_dx(gait_params=GaitParams(**short))
    assert _walk_forward_dx(gait_params=short) < 0.75 * _walk_forward_dx()


def test_train_with_a_gait_file_plays_that_gait_and_records_it(tmp_path, capsys):
    gait = tmp_path / "gait.json"
    gait.write_text(json.dumps({"stride_forward": 0.045, "turn": 0.08}))
    run = tmp_path / "run"
    assert main(["-q", "train", "--setup", "i", "--trials", "1", "--gait", str(gait), "--out", str(run)]) == 0
    recorded = json.loads((run / "config.json").read_text())["env_kwargs"]
    assert recorded == {"gait_params": {**vars(GaitParams()), "stride_forward": 0.045, "turn": 0.08}}
    # The recorded conditions rebuild the same world.
    assert np.isclose(_walk_forward_dx(**recorded), _walk_forward_dx(gait_params={"stride_forward": 0.045, "turn": 0.08}))
    # The default gait adds nothing: a run without --gait and one with the model's own gait record the same.
    own = tmp_path / "own.json"
    own.write_text("{}")
    assert main(["-q", "train", "--setup", "i", "--trials", "1", "--gait", str(own), "--out", str(tmp_path / "r2")]) == 0
    assert json.loads((tmp_path / "r2" / "config.json").read_text())["env_kwargs"] == {}


def test_a_bad_gait_file_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "gait.json"
    for content, message in (("{nope", "not valid JSON"), ('{"stride": 0.1}', "unknown GaitParams field"),
                             ('{"turn": -1}', "must be >= 0")):
        bad.write_text(content)
        assert main(["-q", "train", "--setup", "i", "--trials", "1", "--gait", str(bad),
                     "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "--gait" in err and len(err.splitlines()) == 1, err
    assert main(["-q", "train", "--setup", "i", "--trials", "1", "--gait", str(tmp_path / "none.json"),
                 "--out", str(tmp_path / "x")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["-q", "evaluate", "--policy", "handcoded", "--robot", "dry:", "--gait", str(bad)]) == 2
    assert "the real robot walks its own" in capsys.readouterr().err
    # Every simulation option is refused with a robot, on evaluate too (not silently ignored).
    assert main(["-q", "evaluate", "--policy", "handcoded", "--robot", "dry:", "--variation", "ball"]) == 2
    assert "no meaning with --robot" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
