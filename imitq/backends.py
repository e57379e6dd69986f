"""Where a grid's runs execute: worker processes on this machine (`local`), or tasks on a Ray cluster (`ray`).

A backend takes the grid's job dicts (plain, picklable data) and returns the results in job order. A job's `kind`
(`JOB_KINDS`; "run" when absent) names the function that carries it out, and its `after` lists the indices of earlier
jobs it must wait for: the runs that learn from the teacher wait for the job that records it, while the other runs
start at once. A run's outputs live in its own folder, written atomically and resumed by folder, so a grid that
stopped half-way is simply run again, on either backend, and gives the same files. On the first failing job both
backends stop the queued and running jobs at once and raise that job's error.

Ray is an optional extra (`pip install "robosapien-soccer[ray]"`). Without an address a local Ray instance is started
for the grid; with `--address ADDR` the runs go to a cluster started with `ray start --head` (README, "Sweeps on a
cluster"), whose nodes have this package installed and see the output folder at the same path.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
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
    if address is not None:  # and before the output folder is made (run_ray checks again for its own callers)
        _check_reachable(address)

    def backend(jobs: Sequence[dict], n_workers: int = 1, progress: bool = True) -> list[dict]:
        return run_ray(jobs, address=address, progress=progress)

    return backend


# What a job's "kind" names: (module, function) of what carries it out, imported in the worker, so that a worker
# needs nothing but this module's name.
JOB_KINDS = {"run": ("imitq.experiment", "run_job"), "teacher": ("imitq.reproduce", "record_teacher")}


def _job(job: dict, *_after: Any) -> dict:
    """Carry out one job in a worker (`_after`: the results of the jobs it waited for, which Ray passes in)."""
    import importlib

    from imitq.experiment import ParentGone

    module, name = JOB_KINDS[job.get("kind", "run")]
    try:
        return getattr(importlib.import_module(module), name)(job)
    except ParentGone:
        os._exit(3)  # an orphaned pool worker: its parent is gone, nobody waits for the result


def _after(jobs: Sequence[dict]) -> list[list[int]]:
    """Each job's `after` indices, checked: an unknown kind or a wait on a later job (a cycle) is a programming error."""
    out = []
    for i, job in enumerate(jobs):
        if job.get("kind", "run") not in JOB_KINDS:
            raise ValueError(f"job {i}: kind must be one of {', '.join(JOB_KINDS)}, got {job.get('kind')!r}")
        after = [int(d) for d in job.get("after", ())]
        if any(not 0 <= d < i for d in after):
            raise ValueError(f"job {i}: after must list earlier jobs (0..{i - 1}), got {after}")
        out.append(after)
    return out


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_local(jobs: Sequence[dict], n_workers: int = 1, progress: bool = True) -> list[dict]:
    """Run the jobs in `n_workers` spawned processes (1: in this process, in job order); results in job order.

    A free worker takes the first queued job whose `after` jobs have finished, so a job that waits never holds a worker.
    """
    from tqdm import tqdm

    after = _after(jobs)
    results: list[Any] = [None] * len(jobs)
    with tqdm(total=len(jobs), desc="jobs", unit="job", disable=not progress) as bar:
        if n_workers <= 1 or len(jobs) <= 1:
            for i, job in enumerate(jobs):  # job order already puts every job after the ones it waits for
                results[i] = _job(job)
                bar.update(1)
            return results
        import multiprocessing as mp
        import queue

        # spawn, not fork: the parent may hold MuJoCo/numba state and threads that a fork would copy half-way. One
        # job per process (maxtasksperchild=1), and each run stops at its next episode if this process dies.
        me, n = os.getpid(), min(n_workers, len(jobs))
        finished: queue.SimpleQueue = queue.SimpleQueue()  # (index, error or None, result), as jobs end
        waiting, done, running = list(range(len(jobs))), set(), 0
        # Ctrl-C reaches the whole process group: the workers leave it to this process, which stops the pool,
        # instead of each printing its own KeyboardInterrupt traceback.
        pool = mp.get_context("spawn").Pool(n, initializer=_ignore_sigint, maxtasksperchild=1)
        try:
            while waiting or running:
                for i in [i for i in waiting if done.issuperset(after[i])][: n - running]:
                    waiting.remove(i)
                    running += 1
                    pool.apply_async(_job, ({**jobs[i], "parent_pid": me},),
                                     callback=lambda res, i=i: finished.put((i, None, res)),
                                     error_callback=lambda exc, i=i: finished.put((i, exc, None)))
                i, exc, res = finished.get()
                running -= 1
                if exc is not None:
                    raise exc
                results[i] = res
                done.add(i)
                bar.update(1)
        except BaseException:
            pool.terminate()  # the first error stops the queued and running jobs; their folders resume next time
            raise
        else:
            pool.close()
        finally:
            pool.join()
    return results


CONNECT_TIMEOUT_S = 5.0  # a head node that does not answer a TCP connect in this long is not there


def _check_reachable(address: str) -> None:
    """BackendError unless a TCP connection to `address` ("HOST:PORT" or "ray://HOST:PORT") opens: `ray.init` retries
    an address where nothing listens without end, instead of failing. Other forms ("auto", "local") are Ray's own."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise BackendError(f"--address {address}: cannot reach a Ray cluster there ({exc.strerror or exc}; "
                           "start one with `ray start --head`)") from None


def run_ray(jobs: Sequence[dict], address: str | None = None, progress: bool = True) -> list[dict]:
    """Run each job as a Ray task of one CPU, on the cluster at `address` or a local instance; results in job order."""
    try:
        import ray
    except ImportError as exc:
        raise BackendError(RAY_MISSING) from exc
    from tqdm import tqdm

    started = not ray.is_initialized()
    if started:
        if address is not None:
            _check_reachable(address)
        try:
            # quiet (imitq -q): Ray's INFO lines ("Started a local Ray instance") stay out too
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     logging_level=logging.INFO if progress else logging.WARNING)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise BackendError(f"--address {address}: cannot reach a Ray cluster there ({exc})") from exc
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_job)
        refs: list[Any] = []
        for job, after in zip(jobs, _after(jobs), strict=True):  # Ray starts a task once the refs it is given are ready
            refs.append(task.remote(job, *(refs[d] for d in after)))
        where = {ref: i for i, ref in enumerate(refs)}
        results: list[Any] = [None] * len(jobs)
        pending = list(refs)
        with tqdm(total=len(jobs), desc="jobs", unit="job", disable=not progress) as bar:
            while pending:
                (done,), pending = ray.wait(pending, num_returns=1)
                try:
                    results[where[done]] = ray.get(done)
                except ray.exceptions.RayTaskError as exc:
                    for ref in pending:
                        ray.cancel(ref, force=True)
                    # The run's own error, as the local pool raises it: the wrapper's text is Ray's coloured
                    # traceback of the task (7 lines where a user error is one).
                    raise (exc.cause if isinstance(exc.cause, BaseException) else exc.as_instanceof_cause()) from None
                bar.update(1)
        return results
    finally:
        if started:
            ray.shutdown()
