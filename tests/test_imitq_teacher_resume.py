"""A resume and a grid's reuse of a folder know the teacher by what it holds: a re-recorded teacher is refused, a
moved or copied one is not, and runs that use no teacher do not compare it at all."""

from __future__ import annotations

import csv
import json
import shutil
import sys
from pathlib import Path

import pytest

from imitq.agent import setup_config
from imitq.dataset import save_teacher_dataset
from imitq.experiment import ExperimentConfig, ResumeRefused, run_experiment, run_job

sys.path.insert(0, str(Path(__file__).parent))
from test_imitq_toys import GridSoccerEnv, grid_spec, planner_episodes  # noqa: E402

SPEC = grid_spec()


@pytest.fixture(scope="module")
def episodes():
    return planner_episodes(36)


def _teacher(path: Path, eps) -> str:
    save_teacher_dataset(path, eps, info={"teacher": "planner"})
    return str(path.resolve())


def _run(run_dir: Path, setup: str, trials: int, teacher_data: str | None, resume: bool = False) -> dict:
    cfg = ExperimentConfig(agent=setup_config(setup), trials=trials, seed=2, teacher_data=teacher_data)
    return run_experiment(cfg, run_dir, SPEC, train_env=GridSoccerEnv("training"), test_env=GridSoccerEnv("scoring"),
                          resume=resume)


def _rows(run_dir: Path) -> list[dict]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_a_resume_refuses_a_teacher_re_recorded_since_the_run_began(tmp_path, episodes):
    teacher = _teacher(tmp_path / "teacher", episodes)
    _run(tmp_path / "run", "iv", 1, teacher)
    assert len(json.loads((tmp_path / "run" / "config.json").read_text())["teacher_digest"]) == 64
    _teacher(tmp_path / "teacher", planner_episodes(36, first_seed=500))  # the same path, other episodes
    with pytest.raises(ResumeRefused, match=r"cannot resume, the configuration differs in teacher_data \(the teacher "
                                            r"dataset changed since the run began"):
        _run(tmp_path / "run", "iv", 2, teacher, resume=True)


def test_a_moved_teacher_resumes_and_the_run_is_the_uninterrupted_one(tmp_path, episodes):
    teacher = _teacher(tmp_path / "teacher", episodes)
    _run(tmp_path / "whole", "iv", 3, teacher)
    _run(tmp_path / "part", "iv", 1, teacher)
    moved = tmp_path / "elsewhere"
    shutil.move(teacher, moved)
    _run(tmp_path / "part", "iv", 3, str(moved), resume=True)
    assert _rows(tmp_path / "part") == _rows(tmp_path / "whole")


def test_a_folder_without_the_teacher_digest_still_resumes(tmp_path, episodes):
    teacher = _teacher(tmp_path / "teacher", episodes)
    _run(tmp_path / "run", "ii", 1, teacher)
    cfg_path = tmp_path / "run" / "config.json"
    old = json.loads(cfg_path.read_text())
    del old["teacher_digest"]  # as written before the field
    cfg_path.write_text(json.dumps(old))
    _run(tmp_path / "run", "ii", 2, teacher, resume=True)
    assert json.loads(cfg_path.read_text())["teacher_digest"] is not None  # recorded from now on
    # with no digest in the folder, the teacher is known by its path: another path is still refused
    cfg_path.write_text(json.dumps(old))
    shutil.copytree(teacher, tmp_path / "other")
    with pytest.raises(ResumeRefused, match=r"differs in teacher_data \('"):
        _run(tmp_path / "run", "ii", 3, str(tmp_path / "other"), resume=True)


def test_runs_without_a_teacher_do_not_compare_its_path(tmp_path):
    _run(tmp_path / "run", "iii", 1, "/first/teacher")
    assert json.loads((tmp_path / "run" / "config.json").read_text())["teacher_digest"] is None
    _run(tmp_path / "run", "iii", 2, "/copied/teacher", resume=True)


def test_a_copied_grid_folder_is_reused_with_its_teacher_moved(tmp_path, episodes):
    teacher = _teacher(tmp_path / "grid" / "teacher", episodes)
    for setup in ("i", "iv"):
        _run(tmp_path / "grid" / setup, setup, 1, teacher)
    shutil.copytree(tmp_path / "grid", tmp_path / "copy")
    moved = str((tmp_path / "copy" / "teacher").resolve())
    for setup in ("i", "iv"):  # finished runs of the same configuration: the grid skips them instead of refusing
        cfg = ExperimentConfig(agent=setup_config(setup), trials=1, seed=2, teacher_data=moved)
        done = run_job({"config": cfg.to_json(), "run_dir": str(tmp_path / "copy" / setup), "spec": SPEC.to_json()})
        assert done["skipped"]
    _teacher(tmp_path / "copy" / "teacher", planner_episodes(36, first_seed=500))
    cfg = ExperimentConfig(agent=setup_config("iv"), trials=1, seed=2, teacher_data=moved)
    with pytest.raises(ValueError, match=r"holds a run whose configuration differs in teacher_data \(the teacher "
                                         r"dataset changed since the run began"):
        run_job({"config": cfg.to_json(), "run_dir": str(tmp_path / "copy" / "iv"), "spec": SPEC.to_json()})
