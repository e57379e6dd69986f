"""`imitq reproduce` end to end at a tiny size on the real simulation: the run grid, per-gamma trials, skip on rerun."""

from __future__ import annotations

import csv
import json
import os

import pytest

pytestmark = pytest.mark.slow


def _rows(run_dir):
    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_reproduce_runs_the_grid_and_skips_finished_runs(tmp_path):
    os.environ.setdefault("MUJOCO_GL", "egl")
    pytest.importorskip("tasks.gym_env", reason="the gymnasium soccer envs are not there yet")
    from imitq.cli import reproduce

    out = tmp_path / "rep"
    kw = dict(trials=2, seeds=1, jobs=1, teacher_episodes=2, progress=False, gammas=(0.97, 0.98),
              setups=("i", "iv"), gamma_trials=1)
    report = reproduce(out, **kw)
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert runs == ["setup-i_gamma0.98_seed0", "setup-iv_gamma0.97_seed0", "setup-iv_gamma0.98_seed0"]
    # Fig. 2 runs keep --trials, the extra gamma gets --gamma-trials; two episodes (training, scoring) per trial
    assert len(_rows(out / "runs" / "setup-iv_gamma0.98_seed0")) == 4
    assert len(_rows(out / "runs" / "setup-iv_gamma0.97_seed0")) == 2
    assert json.loads((out / "runs" / "setup-iv_gamma0.97_seed0" / "config.json").read_text())["agent"]["gamma"] == 0.97
    text = report.read_text()
    assert "| iv | 0.97 |" in text and "| i | 0.98 |" in text
    assert (out / "fig2_success_rate.png").stat().st_size > 0 and (out / "fig3_duration.png").stat().st_size > 0
    # the teacher dataset is recorded once, under OUT/teacher, on training situations only (never the scoring test)
    from imitq.dataset import load_teacher_episodes

    teacher = load_teacher_episodes(out / "teacher")
    assert len(teacher) == 2 and {e.meta["kind"] for e in teacher} == {"training"}

    before = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("metrics.csv")}
    reproduce(out, **kw)
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("metrics.csv")} == before


def test_reproduce_without_gammas_runs_fig2_setups_only_with_the_agent_options(tmp_path):
    os.environ.setdefault("MUJOCO_GL", "egl")
    pytest.importorskip("tasks.gym_env", reason="the gymnasium soccer envs are not there yet")
    from imitq.cli import build_parser, reproduce

    assert build_parser().parse_args(["reproduce", "--gammas"]).gammas == []
    out = tmp_path / "rep"
    reproduce(out, trials=1, seeds=1, jobs=1, teacher_episodes=1, progress=False, gammas=(), setups=("iii",),
              agent={"epsilon": 0.1, "epsilon_repeat": 2.0, "gamma": 0.5}, greedy_scoring=True)
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["setup-iii_gamma0.98_seed0"]
    cfg = json.loads((out / "runs" / "setup-iii_gamma0.98_seed0" / "config.json").read_text())
    agent = cfg["agent"]
    assert cfg["greedy_scoring"] is True
    assert (agent["epsilon"], agent["epsilon_repeat"], agent["gamma"]) == (0.1, 2.0, 0.98)  # the grid sets gamma
