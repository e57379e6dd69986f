"""Learning on what the robot sees: teach and train from the head camera and the world model, on the real simulation."""

from __future__ import annotations

import json
import os

import pytest

from tests.conftest import SMALL

pytestmark = pytest.mark.slow


def test_a_camera_mode_teach_and_train_run_learns(tmp_path):
    os.environ.setdefault("MUJOCO_GL", "egl")
    from imitq.cli import main
    from imitq.policy import load_policy

    n_teacher, trials = (2, 1) if SMALL else (36, 20)
    teacher, run = tmp_path / "teacher", tmp_path / "iv"
    assert main(["-q", "teach", "--episodes", str(n_teacher), "--perception", "camera", "--out", str(teacher)]) == 0
    assert main(["-q", "train", "--setup", "iv", "--trials", str(trials), "--window", "10", "--perception", "camera",
                 "--teacher-data", str(teacher), "--out", str(run)]) == 0
    # teacher data, run and policy record the conditions they came from
    assert json.loads((run / "config.json").read_text())["env_kwargs"] == {"perception": "camera"}
    policy = load_policy(run)
    assert policy.meta["info"]["trained_on"]["env_kwargs"] == {"perception": "camera"}
    rows = (run / "metrics.csv").read_text().splitlines()[1:]
    assert len(rows) == 2 * trials
    if not SMALL:  # it learns: it scores in the camera-mode scoring test within 20 trials (CI runs the plumbing only)
        assert any(",scoring," in r and ",success," in r for r in rows)
