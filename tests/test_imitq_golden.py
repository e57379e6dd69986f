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

from imitq.experiment import ExperimentConfig, run_experiment
from imitq.presets import PRESETS, agent_config

sys.path.insert(0, str(Path(__file__).parent))
from test_imitq_toys import GridSoccerEnv, grid_spec, planner_episodes  # noqa: E402

TRIALS = 6

# name -> (preset, setup): the paper's four setups under each preset kept
RUNS = {"i": ("paper", "i"), "ii": ("paper", "ii"), "iii": ("paper", "iii"), "iv": ("paper", "iv")}
GOLDEN = {
    "i": "5a5d3658a47b3d85dc2da18961f0a933b26de6630a001939eb4c809ab7036f53",
    "ii": "0ec352e3831da21e0e513f48ba8e24ad28d87e3b259f5e521b2fa2f70dc51a16",
    "iii": "9d35309194aafaee64a3a3b3eb0201dc0c7c9e8ec83b38cd0abb68987343e3a0",
    "iv": "e633369f72d776d966bbcabb48d2ef277999a701b11e48772c3f355a3e04a950",
}


def _teacher() -> list:
    return planner_episodes(12)


def final_weights_sha256(tmp: Path, name: str) -> str:
    preset, setup = RUNS[name]
    cfg = ExperimentConfig(agent=agent_config(setup, preset), trials=TRIALS, seed=3)
    run_experiment(cfg, tmp, grid_spec(), train_env=GridSoccerEnv("training"), test_env=GridSoccerEnv("scoring"),
                   teacher=_teacher())
    with np.load(tmp / "policy.npz") as z:
        w = np.ascontiguousarray(z["W"], dtype="<f8")
    return hashlib.sha256(w.tobytes()).hexdigest()


def test_every_run_has_a_golden_value():
    assert sorted(GOLDEN) == sorted(RUNS)
    assert {preset for preset, _ in RUNS.values()} == set(PRESETS)  # every preset kept is pinned


@pytest.mark.parametrize("name", sorted(RUNS))
def test_final_weights_are_golden(tmp_path, name):
    assert final_weights_sha256(tmp_path, name) == GOLDEN[name]


if __name__ == "__main__":  # prints the current values, to paste above when a change is meant to change results
    import tempfile

    for name in RUNS:
        with tempfile.TemporaryDirectory() as d:
            print(f'    "{name}": "{final_weights_sha256(Path(d), name)}",')
