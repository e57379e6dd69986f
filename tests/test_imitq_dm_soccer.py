"""run_experiment on the soccer simulation's dm_control envs (`tasks.load`): seeds and scoring positions reach them
as they reach the gymnasium envs."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import tasks  # noqa: E402
from imitq.cli_world import soccer_state_spec  # noqa: E402
from imitq.config import setup_config  # noqa: E402
from imitq.envs import DmEnvAdapter  # noqa: E402
from imitq.experiment import ExperimentConfig, run_experiment  # noqa: E402
from tests.conftest import metrics_rows, policy_weights  # noqa: E402

LIMIT = 8.0  # seconds of simulated time per episode: a few macro actions, enough for the situations to matter
CFG = ExperimentConfig(agent=setup_config("i"), trials=2, seed=1, env_kwargs={"time_limit": LIMIT})


def _dm_run(run_dir: Path, cfg: ExperimentConfig = CFG, resume: bool = False):
    test = tasks.load("scoring_test", time_limit=LIMIT)
    run_experiment(cfg, run_dir, soccer_state_spec(), train_env=tasks.load("training", time_limit=LIMIT),
                   test_env=test, resume=resume)
    return test


def test_seeded_runs_on_dm_envs_repeat_and_match_the_gymnasium_run(tmp_path):
    _dm_run(tmp_path / "dm1")
    _dm_run(tmp_path / "dm2")
    run_experiment(CFG, tmp_path / "ids", soccer_state_spec())
    assert metrics_rows(tmp_path / "dm1") == metrics_rows(tmp_path / "dm2")
    np.testing.assert_array_equal(policy_weights(tmp_path / "dm1"), policy_weights(tmp_path / "dm2"))
    # the gymnasium env's seeded reset re-seeds the same task RNG: the same seed is the same run through either
    assert metrics_rows(tmp_path / "dm1") == metrics_rows(tmp_path / "ids")
    np.testing.assert_array_equal(policy_weights(tmp_path / "dm1"), policy_weights(tmp_path / "ids"))


def test_a_resumed_dm_run_plays_the_scoring_position_it_logs(tmp_path):
    from dataclasses import replace

    _dm_run(tmp_path / "r", replace(CFG, trials=1))
    test = _dm_run(tmp_path / "r", replace(CFG, trials=3), resume=True)
    assert test.task.position == 2
    assert [int(r["situation"]) for r in metrics_rows(tmp_path / "r") if r["kind"] == "scoring"] == [0, 1, 2]
    _dm_run(tmp_path / "whole", replace(CFG, trials=3))
    assert metrics_rows(tmp_path / "r") == metrics_rows(tmp_path / "whole")


class _Unseedable:
    """A dm_env whose reset takes neither a seed nor a position (no task owning an RNG)."""

    def __init__(self, inner):
        self._inner = inner

    def reset(self):
        return self._inner.reset()

    def step(self, action):
        return self._inner.step(action)

    def action_spec(self):
        return self._inner.action_spec()

    def observation_spec(self):
        return self._inner.observation_spec()


def test_a_dm_env_that_cannot_be_seeded_logs_situation_minus_one(tmp_path):
    env = _Unseedable(tasks.load("training", time_limit=LIMIT))
    adapter = DmEnvAdapter(env)
    assert not adapter.seeds_reach_env and not adapter.positions_reach_env
    run_experiment(CFG, tmp_path, soccer_state_spec(), train_env=env,
                   test_env=_Unseedable(tasks.load("scoring_test", time_limit=LIMIT)))
    assert {r["situation"] for r in metrics_rows(tmp_path)} == {"-1"}


def test_a_seeded_dm_reset_restarts_the_scoring_cycle_where_the_gymnasium_one_does():
    import gymnasium as gym

    adapter = DmEnvAdapter(tasks.load("scoring_test", position=3))
    genv = gym.make("RoboSapien/ScoringTest-v0", position=3)
    for seed in (0, 0, 5):  # each seeded reset starts the cycle again at the make-time position
        np.testing.assert_array_equal(adapter.reset(seed=seed), genv.reset(seed=seed)[0])
        assert adapter.env.task.position == genv.unwrapped._env.task.position == 3
