"""`imitq reproduce` end to end at a tiny size on the real simulation: the run grid, per-gamma trials, skip on rerun,
and the backend seam."""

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
    from imitq.backends import run_local
    from imitq.reproduce import reproduce

    seen = []

    def backend(jobs, n_workers, progress=True):  # the seam a cluster backend plugs into
        seen.append([(j.get("kind", "run"), j.get("after", [])) for j in jobs])
        return run_local(jobs, n_workers, progress=progress)

    out = tmp_path / "rep"
    kw = dict(trials=2, seeds=1, jobs=1, teacher_episodes=2, progress=False, gammas=(0.97, 0.98), setups=("i", "iv"),
              gamma_trials=1, backend=backend)
    report = reproduce(out, **kw)
    # the teacher is recorded by the first job, which the two runs of setup iv (imitation) wait for, and run i does not
    assert seen == [[("teacher", []), ("run", []), ("run", [0]), ("run", [0])]]
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert runs == ["setup-i_gamma0.98_seed0", "setup-iv_gamma0.97_seed0", "setup-iv_gamma0.98_seed0"]
    # Fig. 2 runs keep --trials, the extra gamma gets --gamma-trials; two episodes (training, scoring) per trial
    assert len(_rows(out / "runs" / "setup-iv_gamma0.98_seed0")) == 4
    assert len(_rows(out / "runs" / "setup-iv_gamma0.97_seed0")) == 2
    assert json.loads((out / "runs" / "setup-iv_gamma0.97_seed0" / "config.json").read_text())["agent"]["gamma"] == 0.97
    text = report.read_text()
    assert "| iv | 0.97 |" in text and "| i | 0.98 |" in text
    assert "What Fig. 2 shows (gamma 0.98): over trials 2-2, the second half of what all its curves reach" in text
    assert (out / "fig2_success_rate.png").stat().st_size > 0 and (out / "fig3_duration.png").stat().st_size > 0
    # the teacher dataset is recorded once, under OUT/teacher, on training situations only (never the scoring test)
    from imitq.dataset import load_teacher_episodes

    teacher = load_teacher_episodes(out / "teacher")
    assert len(teacher) == 2 and {e.meta["kind"] for e in teacher} == {"training"}

    before = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("metrics.csv")}
    reproduce(out, **kw)
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("metrics.csv")} == before
    assert seen[-1] == [("run", [])] * 3  # the dataset is there: no teacher job, nothing waits
    # the earlier call's timings are not summed beside this call's wall time
    assert "Run: 3 runs x 1/2 trials, seed 0, 1 worker process; all 3 were already finished, so none ran now" \
        in report.read_text()


def test_the_run_line_sums_only_the_runs_run_now():
    from imitq.reproduce import run_line

    jobs = [{"config": {"trials": 5, "seed": s}} for s in (0, 1, 2)]
    timed = {"timing": {"env_s": 10.0, "learner_s": 1.0}}
    line = run_line(jobs, [{**timed, "skipped": True}, timed, {**timed, "skipped": True}], 2, 12.0)
    assert line == ("Run: 3 runs x 5 trials, seeds 0-2, 2 worker processes, 2 already finished (skipped), wall 12 s; "
                    "summed over the 1 run that ran now: env (physics) 10 s, learner 1 s (9.1 % outside physics).")
    one = run_line(jobs[:1], [{**timed, "skipped": True}], 1, 3.0)
    assert one == "Run: 1 run x 5 trials, seed 0, 1 worker process; it was already finished, so none ran now (wall 3 s)."
    # On Ray the cluster places the runs: the line had given this machine's core count as "worker processes".
    assert run_line(jobs[:1], [{**timed, "skipped": True}], None, 3.0).startswith(
        "Run: 1 run x 5 trials, seed 0, one cluster task per run;")


def test_a_grid_that_cannot_be_built_makes_no_folder(tmp_path):
    """A seed past 32 bits had been refused after the output folder was made, which stayed behind empty."""
    from imitq.reproduce import reproduce

    out = tmp_path / "new" / "grid"
    with pytest.raises(ValueError, match="seed must be in"):
        reproduce(out, setups=("i",), gammas=(), seeds=2, trials=1, first_seed=2**32 - 1, teacher_data=None)
    assert not (tmp_path / "new").exists()


def test_the_command_line_builds_the_grid_it_asks_for():
    from imitq.cli import build_parser, reproduce_grid
    from imitq.reproduce import QUICK, grid_jobs

    parse = build_parser().parse_args
    quick = reproduce_grid(parse(["reproduce", "--quick"]))
    assert {k: quick[k] for k in QUICK} == QUICK
    grid = reproduce_grid(parse(["reproduce", "--gammas", "--setups", "iii", "--seeds", "2", "--first-seed", "100",
                                 "--epsilon", "0.1", "--no-symmetry"]))
    jobs = grid_jobs(__import__("pathlib").Path("out"), {}, "teacher", **grid)
    assert [j["config"]["seed"] for j in jobs] == [100, 101]
    agent = jobs[0]["config"]["agent"]
    assert (agent["setup"], agent["gamma"], agent["epsilon"], agent["symmetry"]) == ("iii", 0.98, 0.1, False)
