"""On the real simulation: a short setup-iv run (imitation + memory) beats plain Q-learning (setup i), and the
pre-training + margin extension scores from the first trials, where the paper's setup iv does not yet.

Slow (about a minute and a half): 36 hand-coded teacher episodes (training situations) are recorded first, then two
runs of 20 trials and one of 5. On this simulation setup iv (seed 0) scores its first goals at trials 11-14 (7
successful episodes in 20 trials, 2 in 16), setup i none within 20; 20 is already the small size. With
`pretrain_passes=10, teacher_margin=20` setup iv scores in about 4 of its first 5 scoring tests (imitq README,
"Beyond the paper").

Setup iii with seed 1 scores no goal in 200 trials with the paper's rule; with the count-based reward bonus
(`count_bonus=10, count_bonus_mode="reward"`) its first scoring goal comes in its 6th trial (imitq README, "A count-based
bonus for setup iii"). Two runs of BONUS_TRIALS more.
"""

from __future__ import annotations

import csv
import os

import pytest

pytestmark = pytest.mark.slow

TRIALS = 20
EARLY = 5  # trials of the extension run, compared with the paper's setup iv over the same first trials
BONUS_TRIALS = 7  # setup iii, seed 1: the bonus run's first goal is in its 6th trial


def _rows(run_dir) -> list[dict]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def _successes(run_dir) -> int:
    return sum(r["outcome"] == "success" for r in _rows(run_dir))


def _scoring_successes(run_dir, trials: int) -> int:
    return sum(r["outcome"] == "success" for r in _rows(run_dir) if r["kind"] == "scoring" and int(r["trial"]) < trials)


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """The soccer state spec, 36 recorded teacher episodes, and a scratch folder."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    behaviors = pytest.importorskip("tasks.behaviors", reason="tasks.behaviors (the hand-coded teacher) is not there yet")
    pytest.importorskip("tasks.gym_env", reason="the gymnasium soccer envs are not there yet")
    from imitq.cli import record_teacher_episodes, soccer_state_spec
    from imitq.dataset import load_teacher_episodes, save_teacher_dataset
    from imitq.experiment import SCORING_ID, TRAINING_ID

    tmp = tmp_path_factory.mktemp("learning_sim")
    spec = soccer_state_spec()
    eps = record_teacher_episodes(behaviors.HandCodedPolicy(), TRAINING_ID, SCORING_ID, 36, seed=0, progress=False)
    save_teacher_dataset(tmp / "teacher", eps, info={"teacher": "scripted"})
    teacher = load_teacher_episodes(tmp / "teacher", state_dim=spec.dim, n_actions=4)
    assert len(teacher) == 36 and all(e.outcome == "success" for e in teacher)
    return spec, teacher, tmp


def _run(sim, name: str, setup: str, trials: int, seed: int = 0, **overrides):
    from imitq.agent import setup_config
    from imitq.experiment import ExperimentConfig, run_experiment

    spec, teacher, tmp = sim
    run_dir = tmp / name
    if not (run_dir / "summary.json").exists():
        cfg = ExperimentConfig(agent=setup_config(setup, **overrides), trials=trials, seed=seed)
        run_experiment(cfg, run_dir, spec, teacher=teacher)
    return run_dir


def test_setup_iv_beats_setup_i_on_the_simulation(sim):
    wins = {setup: _successes(_run(sim, setup, setup, TRIALS)) for setup in ("iv", "i")}
    assert wins["iv"] > wins["i"], wins
    assert wins["iv"] >= 3, wins


def test_pretraining_with_margin_scores_in_the_first_trials(sim):
    paper = _scoring_successes(_run(sim, "iv", "iv", TRIALS), EARLY)
    ext = _scoring_successes(_run(sim, "iv-pre10-m20", "iv", EARLY, pretrain_passes=10, teacher_margin=20.0), EARLY)
    assert ext >= 3, (ext, paper)
    assert ext > paper, (ext, paper)


def test_count_bonus_finds_the_goal_where_the_papers_setup_iii_does_not(sim):
    paper = _successes(_run(sim, "iii-s1", "iii", BONUS_TRIALS, seed=1))
    bonus = _successes(_run(sim, "iii-s1-bonus10", "iii", BONUS_TRIALS, seed=1, count_bonus=10.0,
                            count_bonus_mode="reward"))
    assert paper == 0 and bonus >= 1, (paper, bonus)
