"""Shared test setup: headless rendering, the size knob for slow tests, and a loader for the experiment scripts."""

import importlib.util
import os
from pathlib import Path
from types import ModuleType

os.environ.setdefault("MUJOCO_GL", "egl")

SMALL = os.environ.get("ROBOSAPIEN_SMALL", "") not in ("", "0")


def experiment_script(name: str) -> ModuleType:
    """`experiments/<name>.py` as a module (the folder is scripts, not a package)."""
    path = Path(__file__).resolve().parents[1] / "experiments" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def handcoded_durations(positions, **task_kwargs) -> list[float]:
    """The hand-coded behaviour's scoring-test durations (s) from the simulator's exact state, one per start position:
    the bar that the robot's own view (cameras, world model) is held to. Each start must score."""
    import tasks
    from tasks.behaviors import HandCodedPolicy

    env, policy, durations = tasks.load("scoring_test", seed=0, **task_kwargs), HandCodedPolicy(), []
    for k in positions:
        env.task.select_position(k)
        ts = env.reset()
        while not ts.last():
            ts = env.step(policy(ts.observation["state"]))
        assert env.task.outcome == "success", (k, env.task.outcome)
        durations.append(env.physics.data.time)
    return durations


def metrics_rows(run_dir: Path) -> list[dict]:
    """A run folder's metrics.csv, a dict per row (the values as written)."""
    import csv

    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def policy_weights(run_dir: Path):
    """A run folder's policy weights (policy.npz's W)."""
    import numpy as np

    with np.load(run_dir / "policy.npz") as z:
        return z["W"]
