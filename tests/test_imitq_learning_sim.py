"""On the real simulation: a short setup-iv run (imitation + memory) beats plain Q-learning (setup i).

Slow: 36 hand-coded teacher episodes (training situations) are recorded first, then one run of each setup. With the
paper's algorithm setup iv (seed 0) scores its first scoring goal at trial 6 and 8 of its first 20 scoring episodes
(imitq README, results); setup i none. Under ROBOSAPIEN_SMALL (CI) the runs are 7 trials (setup iv scores from trial 6).
"""

from __future__ import annotations

import csv
import os

import pytest

from tests.conftest import SMALL

pytestmark = pytest.mark.slow

TRIALS = 7 if SMALL else 20


def _successes(run_dir) -> int:
    with open(run_dir / "metrics.csv", newline="") as f:
        return sum(r["outcome"] == "success" for r in csv.DictReader(f))


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """The soccer state spec, 36 recorded teacher episodes, and a scratch folder."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from imitq.cli_world import sim_ids, soccer_state_spec
    from imitq.dataset import load_teacher_episodes, save_teacher_dataset
    from imitq.teaching import record_teacher_episodes
    from tasks import behaviors

    tmp = tmp_path_factory.mktemp("learning_sim")
    spec = soccer_state_spec()
    eps = record_teacher_episodes(behaviors.HandCodedPolicy(), sim_ids()[0], 36, seed=0, progress=False)
    save_teacher_dataset(tmp / "teacher", eps, info={"teacher": "scripted"})
    teacher = load_teacher_episodes(tmp / "teacher", state_dim=spec.dim, n_actions=4)
    assert len(teacher) == 36 and all(e.outcome == "success" for e in teacher)
    return spec, teacher, tmp


def test_setup_iv_beats_setup_i_on_the_simulation(sim):
    from imitq.experiment import ExperimentConfig, run_experiment
    from imitq.presets import agent_config

    spec, teacher, tmp = sim
    wins = {}
    for setup in ("iv", "i"):
        cfg = ExperimentConfig(agent=agent_config(setup), trials=TRIALS, seed=0)
        run_experiment(cfg, tmp / setup, spec, teacher=teacher)
        wins[setup] = _successes(tmp / setup)
    assert wins["iv"] > wins["i"], wins
    assert wins["iv"] >= 2, wins
