"""Golden values: sha256 of the final weights of short toy runs, one per setup (and preset).

A refactor that must not change results keeps these hashes; a change that is meant to change results updates them in
its own commit and says so. The runs are the toy grid soccer of `test_imitq_toys` with the planner's teacher.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np
import pytest

from imitq.agent import setup_config
from imitq.envs import adapt
from imitq.experiment import ExperimentConfig, run_episode, run_experiment

sys.path.insert(0, str(Path(__file__).parent))
from test_imitq_toys import GridSoccerEnv, PlannerTeacher, grid_spec  # noqa: E402

TRIALS = 6

# name -> (setup, AgentConfig overrides): the paper's four setups and the candidate step-size rule
RUNS = {"i": ("i", {}), "ii": ("ii", {}), "iii": ("iii", {}), "iv": ("iv", {}), "iv-l2": ("iv", {"step_norm": "l2"})}
GOLDEN = {
    "i": "f4ea72d4abbb72388574be62c3fd676a397358c04fe81ff8345a8258709c06f5",
    "ii": "0361224a906f012a187d7c99ec27cabb74f27a60d44acf38c12653a8eeb3e702",
    "iii": "e5dbe83ea8936b3a656e34a315fa005f2d56001f0e2355d536da8416f7c67dd1",
    "iv": "20199664ee6e06f88a64e976d6b5dbdf7aab8204c753ab47d7d794e4cc6a0e89",
    "iv-l2": "e633369f72d776d966bbcabb48d2ef277999a701b11e48772c3f355a3e04a950",
}


def _teacher() -> list:
    env = adapt(GridSoccerEnv("training"))
    teacher = PlannerTeacher(env.env)
    eps, seed = [], 100
    while len(eps) < 12:
        teacher.reset()
        r = run_episode(env, teacher, seed=seed)
        seed += 1
        if r.outcome == "success":
            r.episode.source = "teacher"
            eps.append(r.episode)
    return eps


def final_weights_sha256(tmp: Path, name: str) -> str:
    setup, overrides = RUNS[name]
    cfg = ExperimentConfig(agent=setup_config(setup, **overrides), trials=TRIALS, seed=3)
    run_experiment(cfg, tmp, grid_spec(), train_env=GridSoccerEnv("training"), test_env=GridSoccerEnv("scoring"),
                   teacher=_teacher())
    with np.load(tmp / "policy.npz") as z:
        w = np.ascontiguousarray(z["W"], dtype="<f8")
    return hashlib.sha256(w.tobytes()).hexdigest()


def test_every_run_has_a_golden_value():
    assert sorted(GOLDEN) == sorted(RUNS)


@pytest.mark.parametrize("name", sorted(RUNS))
def test_final_weights_are_golden(tmp_path, name):
    assert final_weights_sha256(tmp_path, name) == GOLDEN[name]


if __name__ == "__main__":  # prints the current values, to paste above when a change is meant to change results
    import tempfile

    for name in RUNS:
        with tempfile.TemporaryDirectory() as d:
            print(f'    "{name}": "{final_weights_sha256(Path(d), name)}",')
