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
    "i": "3c81cb21b3edc42b052288e9d5252a2d2bb0aa6cd069e17a5c29acdffaafc8cc",
    "ii": "405238a85c82fa0ed9da16ea5d3964106896afad1c7e8682ae2762fc13fac4f6",
    "iii": "3f1468b524a0aa5a006c57069ef56bccf4324e935a285bfd17ccb7af3b78f080",
    "iv": "75ec2019c15bb088b47b186dda47003ab1286a36f6e452d3085084eec29e6ffc",
    "iv-l2": "87a7842bf7220638d7ea2d0560a1016289e6ea9d1cb5aea62661a6b2b1af8d95",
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
