"""On the real simulation: a short setup-iv run (imitation + memory) beats plain Q-learning (setup i).

Slow (about a minute): 36 hand-coded teacher episodes (training situations) are recorded first, then two runs of 20
trials. On this simulation setup iv (seed 0) scores its first goals at trials 11-14 (7 successful episodes in 20
trials, 2 in 16), setup i none within 20; 20 is already the small size.
"""

from __future__ import annotations

import csv
import os

import pytest

pytestmark = pytest.mark.slow

TRIALS = 20


def _successes(run_dir) -> int:
    with open(run_dir / "metrics.csv", newline="") as f:
        return sum(r["outcome"] == "success" for r in csv.DictReader(f))


def test_setup_iv_beats_setup_i_on_the_simulation(tmp_path):
    os.environ.setdefault("MUJOCO_GL", "egl")
    behaviors = pytest.importorskip("tasks.behaviors", reason="tasks.behaviors (the hand-coded teacher) is not there yet")
    pytest.importorskip("tasks.gym_env", reason="the gymnasium soccer envs are not there yet")
    from imitq.agent import setup_config
    from imitq.cli import record_teacher_episodes, soccer_state_spec
    from imitq.dataset import load_teacher_episodes, save_teacher_dataset
    from imitq.experiment import SCORING_ID, TRAINING_ID, ExperimentConfig, run_experiment

    spec = soccer_state_spec()
    eps = record_teacher_episodes(behaviors.HandCodedPolicy(), TRAINING_ID, SCORING_ID, 36, seed=0, progress=False)
    save_teacher_dataset(tmp_path / "teacher", eps, info={"teacher": "scripted"})
    teacher = load_teacher_episodes(tmp_path / "teacher", state_dim=spec.dim, n_actions=4)
    assert len(teacher) == 36 and all(e.outcome == "success" for e in teacher)
    wins = {}
    for setup in ("iv", "i"):
        cfg = ExperimentConfig(agent=setup_config(setup), trials=TRIALS, seed=0)
        run_experiment(cfg, tmp_path / setup, spec, teacher=teacher)
        wins[setup] = _successes(tmp_path / setup)
    assert wins["iv"] > wins["i"], wins
    assert wins["iv"] >= 3, wins
