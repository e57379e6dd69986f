"""The peer-library example runs end to end where its extra (`.[peers]`) is installed."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "sb3_dqn.py"


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None, reason="stable-baselines3 not installed")
def test_sb3_example_trains_and_evaluates():
    # MUJOCO_GL=egl as on a headless machine: the setting under which SB3's torch/triton can segfault (tasks/gl.py).
    res = subprocess.run([sys.executable, str(EXAMPLE), "--dqn-steps", "40", "--ppo-steps", "16", "--n-envs", "2"],
                         capture_output=True, text=True, timeout=900, env={**os.environ, "MUJOCO_GL": "egl"})
    assert res.returncode == 0, res.stderr[-3000:]
    assert "DQN on Training-v0" in res.stdout and "PPO on a vector env" in res.stdout
    assert "'success_rate'" in res.stdout


def test_sb3_example_rejects_a_bad_budget():
    res = subprocess.run([sys.executable, str(EXAMPLE), "--dqn-steps", "0"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "--dqn-steps" in res.stderr and "Traceback" not in res.stderr
