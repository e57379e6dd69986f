"""Where a grid's runs execute (imitq.backends): the local pool stops at the first error, a run that learns from the
teacher waits for the job that records it, and Ray gives the same files."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest


def _grid(out: Path, teacher: str, **kw) -> list[dict]:
    from imitq.cli_world import soccer_state_spec
    from imitq.reproduce import grid_jobs

    return grid_jobs(out, soccer_state_spec().to_json(), teacher, **kw)


@pytest.fixture(scope="module")
def teacher(tmp_path_factory) -> str:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from imitq.reproduce import ensure_teacher

    return ensure_teacher(tmp_path_factory.mktemp("teach"), 2, progress=False)


def test_unknown_backend_and_a_stray_address_are_one_line_errors():
    from imitq.backends import BackendError, make_backend

    with pytest.raises(BackendError, match="expected one of local, ray"):
        make_backend("dask")
    with pytest.raises(BackendError, match="needs --backend ray"):
        make_backend("local", "127.0.0.1:6379")


def test_the_command_line_names_a_bad_backend_in_one_line(capsys):
    from imitq.cli import main

    assert main(["reproduce", "--address", "127.0.0.1:1", "--out", "unused"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["imitq: error: --address is a Ray cluster's address: it needs --backend ray"]


def test_an_address_where_no_cluster_listens_is_one_line_at_once(tmp_path, capsys):
    """`ray.init` retries an address where nothing listens without end: the grid says so in one line instead."""
    pytest.importorskip("ray")
    import socket

    from imitq.cli import main

    with socket.socket() as s:  # a port nothing listens on: bound, never listening
        s.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{s.getsockname()[1]}"
        t0 = time.perf_counter()
        assert main(["reproduce", "--backend", "ray", "--address", address, "--seeds", "1", "--trials", "1",
                     "--setups", "i", "--gammas", "--out", str(tmp_path / "r"), "-q"]) == 2
    assert time.perf_counter() - t0 < 30
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"imitq: error: --address {address}: cannot reach a Ray cluster there"), err
    assert not (tmp_path / "r").exists()  # checked before --out is made


def test_a_backend_that_cannot_start_leaves_no_folder_behind(tmp_path):
    """A cluster that answers but is not Ray's: the backend fails as it starts, after the grid made its --out."""
    from imitq.backends import BackendError
    from imitq.reproduce import reproduce

    def unreachable(jobs, n_workers, progress=True):
        raise BackendError("--address HOST:1: cannot reach a Ray cluster there")

    (tmp_path / "kept").mkdir()
    out = tmp_path / "kept" / "new" / "grid"
    with pytest.raises(BackendError):
        reproduce(out, backend=unreachable, setups=("i",), gammas=(), seeds=1, trials=1, progress=False)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["kept"]  # what was there before stays


def test_the_local_pool_stops_queued_runs_at_the_first_error(tmp_path, teacher):
    from imitq.backends import run_local

    good = _grid(tmp_path, teacher, setups=("i",), gammas=(), seeds=3, trials=3)
    bad = dict(good[0], config={**good[0]["config"], "trials": -1}, run_dir=str(tmp_path / "bad"))  # ValueError
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="trials must be >= 0"):
        run_local([bad, *good], n_workers=2, progress=False)
    assert time.perf_counter() - t0 < 120
    # the last queued run never started: the error stopped the pool instead of waiting for every run
    assert not (Path(good[-1]["run_dir"]) / "metrics.csv").exists()


def test_a_job_may_wait_only_for_an_earlier_job_of_a_known_kind():
    from imitq.backends import run_local

    with pytest.raises(ValueError, match=r"job 0: after must list earlier jobs \(0..-1\), got \[1\]"):
        run_local([{"after": [1]}, {}], n_workers=2, progress=False)
    with pytest.raises(ValueError, match="job 1: kind must be one of run, teacher, got 'sweep'"):
        run_local([{}, {"kind": "sweep"}], n_workers=2, progress=False)


def test_the_runs_that_learn_from_the_teacher_wait_for_its_recording_and_the_others_do_not(tmp_path):
    from imitq.backends import run_local
    from imitq.dataset import load_teacher_episodes
    from imitq.reproduce import with_teacher_job

    teacher = str((tmp_path / "teacher").resolve())
    runs = _grid(tmp_path, teacher, setups=("iv", "i"), gammas=(), seeds=1, trials=1)
    jobs = with_teacher_job(tmp_path, runs, 2, None)
    assert [(j.get("kind", "run"), j.get("after", [])) for j in jobs] == [("teacher", []), ("run", [0]), ("run", [])]
    # Two workers: the teacher and run i (the first job that waits for nothing) start together; run iv, next in the
    # queue, reads the dataset, and would fail if it started beside the recording.
    results = run_local(jobs, n_workers=2, progress=False)
    assert results[0] == {"teacher": teacher} and len(load_teacher_episodes(teacher)) == 2
    assert [r["trials"] for r in results[1:]] == [1, 1]


def test_a_grid_where_no_run_learns_from_the_teacher_records_none(tmp_path):
    from imitq.reproduce import with_teacher_job

    runs = _grid(tmp_path, str(tmp_path / "teacher"), setups=("i", "iii"), gammas=(), seeds=1, trials=1)
    assert with_teacher_job(tmp_path, runs, 2, None) == runs
    fig3 = _grid(tmp_path, str(tmp_path / "teacher"), setups=("i",), gammas=(0.97,), seeds=1, trials=1)  # a setup iv
    assert [j.get("kind", "run") for j in with_teacher_job(tmp_path, fig3, 2, None)] == ["teacher", "run", "run"]


def test_ray_runs_the_grid_into_the_same_files_as_the_local_pool(tmp_path, teacher):
    ray = pytest.importorskip("ray", reason="Ray is an optional extra (pip install '.[ray]')")
    from imitq.backends import make_backend, run_local

    kw = dict(setups=("iv", "i"), gammas=(), seeds=1, trials=1)
    local = run_local(_grid(tmp_path / "local", teacher, **kw), 1, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    # On Ray the teacher is recorded by a task too, and run iv's task waits for it (the same 2 episodes, seed 0)
    from imitq.reproduce import with_teacher_job

    own = str((tmp_path / "ray" / "teacher").resolve())
    try:
        remote = make_backend("ray")(with_teacher_job(tmp_path / "ray", _grid(tmp_path / "ray", own, **kw), 2, None), 2,
                                     progress=False)
        assert ray.is_initialized()  # a running instance is used, not shut down
        # resume by folder: a finished run is skipped on a second call, on Ray as locally
        again = make_backend("ray")(_grid(tmp_path / "ray", own, **kw), 2, progress=False)
        # A run's error is the run's own, as the local pool raises it, not Ray's 7-line coloured task traceback.
        good = _grid(tmp_path / "ray-bad", own, setups=("i",), gammas=(), seeds=1, trials=1)
        bad = dict(good[0], config={**good[0]["config"], "trials": -1})
        with pytest.raises(ValueError) as failed:
            make_backend("ray")([bad], 2, progress=False)
        assert str(failed.value).startswith("trials must be >= 0") and "\n" not in str(failed.value)
    finally:
        ray.shutdown()
    assert remote[0] == {"teacher": own}
    assert [r["final_success_rate"] for r in remote[1:]] == [r["final_success_rate"] for r in local]
    assert all(r.get("skipped") for r in again)
    for name in ("setup-i_gamma0.98_seed0", "setup-iv_gamma0.98_seed0"):
        for f in ("metrics.csv", "policy.npz"):
            a, b = tmp_path / "local" / "runs" / name / f, tmp_path / "ray" / "runs" / name / f
            assert a.read_bytes() == b.read_bytes(), (name, f)


def test_a_quiet_ray_grid_prints_no_ray_info_lines(capfd):
    """imitq -q reproduce --backend ray had still printed Ray's 'Started a local Ray instance' INFO line."""
    pytest.importorskip("ray", reason="Ray is an optional extra (pip install '.[ray]')")
    from imitq.backends import run_ray

    assert run_ray([], progress=False) == []
    assert "Started a local Ray instance" not in capfd.readouterr().err
