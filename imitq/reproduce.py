"""The paper's experiments as a grid of runs: Fig. 2 (setups i-iv at gamma 0.98) and Fig. 3 (setup iv by gamma).

`grid_jobs` lists the runs as plain, picklable job dicts (`imitq.experiment.run_job` runs one); `reproduce` puts the
job that records the teacher dataset first (the runs that learn from it wait for it, the others start at once; a grid
where no run learns from it records none), hands the jobs to a *backend* and writes the figures and the report. A
backend is any callable `backend(jobs, n_workers, progress=bool) -> list of results` (in job order) that honours each
job's `kind` and `after` (`imitq.backends`); the default is the local process pool, `imitq.backends.run_local`;
`imitq.backends.make_backend("ray", address)` runs the same jobs on a Ray cluster.

Finished runs are skipped and interrupted ones resume, so the same command can simply be run again.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from imitq.atomic import make_folder
from imitq.callbacks import Callback
from imitq.config import MEMORY_SIZE, SETUPS, SUCCESS_WINDOW, TRIALS
from imitq.presets import DEFAULT_PRESET, agent_config
from imitq.words import count, noun

Backend = Callable[..., list[dict]]  # backend(jobs, n_workers, progress=bool) -> results in job order
FIG2_GAMMA = 0.98
FIG3_GAMMAS = (0.97, 0.98, 0.99, 1.0)
SETUP_ORDER = tuple(SETUPS)  # the paper's order, the one the setups are declared in
# `reproduce --quick`: Fig. 2 only, one seed of each setup for 30 trials with a 10-episode success window: 203 s on
# one core, teacher recording included (imitq/README.md, Results, says what it shows and how far one seed goes)
QUICK = {"setups": SETUP_ORDER, "gammas": (), "seeds": 1, "trials": 30, "window": 10}
# `reproduce` without --quick: the paper's figures, every setup at Fig. 2's discount and setup iv at Fig. 3's, 5 seeds
# of the paper's 200 trials each
GRID = {"setups": SETUP_ORDER, "gammas": FIG3_GAMMAS, "seeds": 5, "trials": TRIALS, "window": SUCCESS_WINDOW}


def extra_gammas(setups: Sequence[str], gammas: Sequence[float]) -> list[float]:
    """The discounts of `gammas` that add setup iv runs to Fig. 2's (`gamma_seeds` / `gamma_trials` size those): all
    but Fig. 2's own, where setup iv is in `setups`; each once."""
    fig2 = {(s, FIG2_GAMMA) for s in setups}
    return [g for g in dict.fromkeys(float(g) for g in gammas) if ("iv", g) not in fig2]


def grid_jobs(out: Path, spec_json: dict, teacher_data: str, *, setups: Sequence[str] = GRID["setups"],
              gammas: Sequence[float] = GRID["gammas"], seeds: int = GRID["seeds"], first_seed: int = 0,
              trials: int = GRID["trials"], gamma_seeds: int | None = None, gamma_trials: int | None = None,
              window: int = GRID["window"], preset: str = DEFAULT_PRESET, overrides: dict[str, Any] | None = None,
              env_kwargs: dict[str, Any] | None = None) -> list[dict]:
    """One job per (setup, gamma, seed): Fig. 2's setups at FIG2_GAMMA with `seeds` seeds and `trials` trials, then
    setup iv at each other gamma with `gamma_seeds` / `gamma_trials` (default the same). Seeds count from
    `first_seed` (the held-out seeds start at 100). `overrides` (dotted AgentConfig paths) apply to every run;
    the grid sets setup and gamma itself."""
    from imitq.experiment import ExperimentConfig

    over = {k: v for k, v in (overrides or {}).items() if k not in ("setup", "gamma")}
    plan: dict[tuple[str, float], tuple[int, int]] = {(s, FIG2_GAMMA): (seeds, trials) for s in setups}
    for g in extra_gammas(setups, gammas):
        plan[("iv", g)] = (seeds if gamma_seeds is None else gamma_seeds, trials if gamma_trials is None else gamma_trials)
    # A folder is named by the discount's %g (6 significant digits): two discounts that print alike would share
    # their runs' folders, the second refused as a different configuration after the first had run.
    named: dict[str, float] = {}
    for setup, gamma in plan:
        other = named.setdefault(_config_name(setup, gamma), gamma)
        if other != gamma:
            raise ValueError(f"gammas {other!r} and {gamma!r} would share the run folders "
                             f"{_config_name(setup, gamma)}_seed*: give discounts that differ within 6 significant "
                             "digits")
    jobs = []
    for (setup, gamma), (n_seeds, n_trials) in plan.items():
        agent = agent_config(setup, preset, {**over, "gamma": gamma})
        for seed in range(first_seed, first_seed + n_seeds):
            cfg = ExperimentConfig(agent=agent, trials=n_trials, seed=seed, window=window, teacher_data=teacher_data,
                                   env_kwargs=dict(env_kwargs or {}), label=f"{setup}/g{gamma:g}/s{seed}")
            jobs.append({"config": cfg.to_json(), "spec": spec_json,
                         "run_dir": str(out / "runs" / f"{_config_name(setup, gamma)}_seed{seed}")})
    return jobs


def _config_name(setup: str, gamma: float) -> str:
    """The run folders' name of a (setup, gamma) of the grid, before its `_seed<k>`."""
    return f"setup-{setup}_gamma{gamma:g}"


# The teacher a grid records into OUT/teacher: the hand-coded behaviour, from reset seed 0.
GRID_TEACHER = {"teacher": "scripted", "seed": 0}


def ensure_teacher(out: Path, episodes: int, progress: bool = True, env_kwargs: dict[str, Any] | None = None,
                   callbacks: Sequence[Callback] = ()) -> str:
    """OUT/teacher, recorded with the hand-coded behaviour on training situations (seed 0) unless it is there, under
    the same conditions (`env_kwargs`: perception, variation) as the grid's runs, which its env_spec records."""
    from imitq.dataset import has_teacher_dataset

    path = out / "teacher"
    if not has_teacher_dataset(path):
        from imitq.cli_world import hand_coded, sim_ids
        from imitq.dataset import save_teacher_dataset
        from imitq.envs import adapt
        from imitq.teaching import record_teacher_episodes

        train_id, scoring_id = sim_ids()
        kw = dict(env_kwargs or {})
        eps = record_teacher_episodes(hand_coded(), adapt(train_id, **kw), episodes, seed=GRID_TEACHER["seed"],
                                      progress=progress, callbacks=callbacks)
        save_teacher_dataset(path, eps, description="hand-coded teacher episodes",
                             info={**GRID_TEACHER, "env_kwargs": kw},
                             env_id=train_id, eval_env_id=scoring_id, env_kwargs=kw)
    return str(path.resolve())


def check_recorded_teacher(path: Path, episodes: int, env_kwargs: dict[str, Any] | None) -> None:
    """TeacherDataError where the teacher an earlier call recorded at `path` (OUT/teacher) is not the one this grid
    would record: another number of episodes, another teacher or seed, or other conditions (perception, variation).
    The grid would otherwise go on with it without a word; given as `--teacher-data` it is used as it is."""
    from imitq.dataset import TeacherDataError, teacher_info

    info = teacher_info(path)
    kw = dict(env_kwargs or {})
    differ = [f"{k} {info[k]!r} ({v!r} asked)" for k, v in GRID_TEACHER.items() if k in info and info[k] != v]
    if "n_episodes" in info and info["n_episodes"] != episodes:
        differ.append(f"{count(info['n_episodes'], 'episode')} ({episodes} asked)")
    if "env_kwargs" in info and (info["env_kwargs"] or {}) != kw:
        differ.append(f"conditions {info['env_kwargs'] or 'the defaults'} ({kw or 'the defaults'} asked)")
    if differ:
        raise TeacherDataError(f"{path} holds the teacher an earlier grid recorded, with {'; '.join(differ)}: "
                               f"give it as --teacher-data {path} to use it as it is, or choose another --out")


def record_teacher(job: dict) -> dict:
    """A grid's teacher job (`kind` "teacher", run by a backend like the runs): `ensure_teacher` in a worker, which
    stops, as a run does, once the pool's process is gone ("parent_pid")."""
    from imitq.experiment import parent_watch

    return {"teacher": ensure_teacher(Path(job["out"]), job["episodes"], progress=False, env_kwargs=job["env_kwargs"],
                                      callbacks=parent_watch(job))}


def with_teacher_job(out: Path, runs: list[dict], episodes: int, env_kwargs: dict[str, Any] | None) -> list[dict]:
    """The job that records OUT/teacher, then `runs`, those that learn from the teacher waiting for it (`after`);
    `runs` alone where none of them learns from it (a grid of setups i and iii), which records no teacher.

    The runs that need no teacher start while it is recorded, instead of every worker idling."""
    from imitq.experiment import ExperimentConfig

    learns = [ExperimentConfig.from_json(j["config"]).agent.needs_teacher for j in runs]
    if not any(learns):
        return list(runs)
    teacher = {"kind": "teacher", "out": str(out), "episodes": episodes, "env_kwargs": dict(env_kwargs or {})}
    return [teacher, *({**j, "after": [0]} if learn else j for j, learn in zip(runs, learns, strict=True))]


def run_line(job_list: list[dict], results: list[dict], jobs: int | None, wall: float) -> str:
    """The report's "Run:" line: the grid, and the time of this call. The runs finished before it (skipped) are
    counted apart, as their timing is an earlier call's; a resumed run's timing is its part run now."""
    ran = [r for r in results if not r.get("skipped")]
    env_s = sum(r["timing"]["env_s"] for r in ran if "timing" in r)
    learn_s = sum(r["timing"]["learner_s"] for r in ran if "timing" in r)
    n_trials = sorted({j["config"]["trials"] for j in job_list})
    n_seeds = sorted({j["config"]["seed"] for j in job_list})
    done = len(results) - len(ran)
    seeds = f"seed {n_seeds[0]}" if len(n_seeds) == 1 else f"seeds {n_seeds[0]}-{n_seeds[-1]}"
    line = (f"Run: {count(len(job_list), 'run')} x {'/'.join(map(str, n_trials))} {noun(max(n_trials), 'trial')}, "
            f"{seeds}, {count(jobs, 'worker process', 'worker processes') if jobs else 'one cluster task per run'}")
    if not ran:
        finished = "it was already finished" if done == 1 else f"all {done} were already finished"
        return f"{line}; {finished}, so none ran now (wall {wall:.0f} s)."
    line += f", {done} already finished (skipped)" if done else ""
    return (f"{line}, wall {wall:.0f} s; summed over the {count(len(ran), 'run')} that ran now: env (physics) {env_s:.0f} s, "
            f"learner {learn_s:.0f} s ({100 * learn_s / max(env_s + learn_s, 1e-9):.1f} % outside physics).")


def reproduce(out: str | Path, *, jobs: int | None = 1, teacher_data: str | None = None, teacher_episodes: int = MEMORY_SIZE,
              progress: bool = True, backend: Backend | None = None, **grid: Any) -> Path:
    """Teach (once, where a run of the grid learns from the teacher and no `teacher_data` is given), run the grid
    (`grid_jobs` keywords) on `backend`, and write figures and report.md. `jobs`: the local pool's processes, or
    None where the backend places the runs itself (a Ray cluster: one task per run)."""
    from imitq.backends import BackendError
    from imitq.cli_world import action_names, soccer_state_spec
    from imitq.dataset import has_teacher_dataset, holds_only_a_dataset
    from imitq.experiment import ExperimentConfig
    from imitq.figures import make_figures

    out = Path(out)
    if backend is None:
        from imitq.backends import run_local as backend
    spec = soccer_state_spec()
    if teacher_data:  # read it once here, so a bad path or format fails before anything is written (TeacherDataError)
        from imitq.dataset import load_teacher_episodes

        load_teacher_episodes(teacher_data, state_dim=spec.dim, n_actions=len(action_names()))
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out} is a file, not an output folder; choose a new folder")
    if holds_only_a_dataset(out):  # `imitq teach --out` replaces such a folder whole: the grid would go with it
        raise FileExistsError(f"{out} holds a teacher dataset (imitq teach); the grid needs a folder of its own "
                              "(give the dataset as --teacher-data)")
    teacher = str(Path(teacher_data).resolve()) if teacher_data else str((out / "teacher").resolve())
    job_list = grid_jobs(out, spec.to_json(), teacher, **grid)  # a bad grid is refused before any folder is made
    if not teacher_data and has_teacher_dataset(out / "teacher") and any(
            ExperimentConfig.from_json(j["config"]).agent.needs_teacher for j in job_list):
        check_recorded_teacher(out / "teacher", teacher_episodes, grid.get("env_kwargs"))
    made = [p for p in (out, *out.parents) if not p.exists()]  # the folders this call makes, innermost first
    make_folder(out, "output folder")
    t0 = time.perf_counter()
    queued = (job_list if teacher_data or has_teacher_dataset(out / "teacher")
              else with_teacher_job(out, job_list, teacher_episodes, grid.get("env_kwargs")))
    try:
        results = backend(queued, jobs or 1, progress=progress)[len(queued) - len(job_list):]
    except BackendError:  # the backend could not start (no cluster there): take back the folders made, if still empty
        for folder in made:
            try:
                folder.rmdir()
            except OSError:
                break
        raise
    wall = time.perf_counter() - t0
    extra = run_line(job_list, results, jobs, wall)
    make_figures([Path(j["run_dir"]) for j in job_list], out, extra_md=extra)
    return out / "report.md"
