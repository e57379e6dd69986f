"""Where a grid's runs execute: worker processes on this machine (`local`), or tasks on a Ray cluster (`ray`).

A backend takes the grid's job dicts (plain, picklable data; `imitq.experiment.run_job` runs one) and returns the
results in job order. A run's outputs live in its own folder, written atomically and resumed by folder, so a grid
that stopped half-way is simply run again, on either backend, and gives the same files. On the first failing run
both backends stop the queued and running runs at once and raise that run's error.

Ray is an optional extra (`pip install "robosapien-soccer[ray]"`). Without an address a local Ray instance is started
for the grid; with `--address ADDR` the runs go to a cluster started with `ray start --head` (README, "Sweeps on a
cluster"), whose nodes have this package installed and see the output folder at the same path.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

BACKENDS = ("local", "ray")
RAY_MISSING = '--backend ray needs Ray, an optional extra: pip install "robosapien-soccer[ray]"'
Backend = Callable[..., list[dict]]  # backend(jobs, n_workers, progress=bool) -> results in job order


class BackendError(Exception):
    """A backend cannot run (Ray missing, no cluster at the address): one line for the user."""


def make_backend(name: str = "local", address: str | None = None) -> Backend:
    """The backend called `name` (one of BACKENDS); `address` is a Ray cluster's, for `ray` only."""
    if name not in BACKENDS:
        raise BackendError(f"--backend: expected one of {', '.join(BACKENDS)}, got {name!r}")
    if name == "local":
        if address is not None:
            raise BackendError("--address is a Ray cluster's address: it needs --backend ray")
        return run_local
    import importlib.util

    if importlib.util.find_spec("ray") is None:  # say so before any teacher recording or run starts
        raise BackendError(RAY_MISSING)

    def backend(jobs: Sequence[dict], n_workers: int = 1, progress: bool = True) -> list[dict]:
        return run_ray(jobs, address=address, progress=progress)

    return backend


def _job(job: dict) -> dict:
    """`run_job` in a worker; imported here so that a worker needs nothing but this module's name."""
    from imitq.experiment import ParentGone, run_job

    try:
        return run_job(job)
    except ParentGone:
        os._exit(3)  # an orphaned pool worker: its parent is gone, nobody waits for the result


def _indexed(item: tuple[int, dict]) -> tuple[int, dict]:
    return item[0], _job(item[1])


def run_local(jobs: Sequence[dict], n_workers: int = 1, progress: bool = True) -> list[dict]:
    """Run the jobs in `n_workers` spawned processes (1: in this process); results in job order."""
    from tqdm import tqdm

    results: list[Any] = [None] * len(jobs)
    with tqdm(total=len(jobs), desc="runs", unit="run", disable=not progress) as bar:
        if n_workers <= 1 or len(jobs) <= 1:
            for i, job in enumerate(jobs):
                results[i] = _job(job)
                bar.update(1)
            return results
        import multiprocessing as mp

        # spawn, not fork: the parent may hold MuJoCo/numba state and threads that a fork would copy half-way. One
        # run per process (maxtasksperchild=1), and each run stops at its next episode if this process dies.
        me = os.getpid()
        pool = mp.get_context("spawn").Pool(min(n_workers, len(jobs)), maxtasksperchild=1)
        try:
            for i, res in pool.imap_unordered(_indexed, [(i, {**j, "parent_pid": me}) for i, j in enumerate(jobs)]):
                results[i] = res
                bar.update(1)
        except BaseException:
            pool.terminate()  # the first error stops the queued and running runs; their folders resume next time
            raise
        else:
            pool.close()
        finally:
            pool.join()
    return results


def run_ray(jobs: Sequence[dict], address: str | None = None, progress: bool = True) -> list[dict]:
    """Run each job as a Ray task of one CPU, on the cluster at `address` or a local instance; results in job order."""
    try:
        import ray
    except ImportError as exc:
        raise BackendError(RAY_MISSING) from exc
    from tqdm import tqdm

    started = not ray.is_initialized()
    if started:
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise BackendError(f"--address {address}: cannot reach a Ray cluster there ({exc})") from exc
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_job)
        refs = [task.remote(job) for job in jobs]
        where = {ref: i for i, ref in enumerate(refs)}
        results: list[Any] = [None] * len(jobs)
        pending = list(refs)
        with tqdm(total=len(jobs), desc="runs", unit="run", disable=not progress) as bar:
            while pending:
                (done,), pending = ray.wait(pending, num_returns=1)
                try:
                    results[where[done]] = ray.get(done)
                except ray.exceptions.RayTaskError as exc:
                    for ref in pending:
                        ray.cancel(ref, force=True)
                    raise exc.as_instanceof_cause() from None
                bar.update(1)
        return results
    finally:
        if started:
            ray.shutdown()
