"""The experiment protocol (paper §7): trials, success-rate windows, metrics.csv, checkpoints and resume.

A trial is one episode in a training situation followed by one scoring-test episode. The success rate is the share of
goals among the last `window` (50; 20 on the robot) scoring episodes, the history starting as `window` failures
(Fig. 2); the second criterion is the mean duration of the last 50 successful scoring episodes (Fig. 3).

Situations, reproducibly: training episode of trial k resets with seed `derive_seed(seed, k, TRAINING)`; scoring
episode of trial k resets with seed `derive_seed(seed, k, SCORING)` and `options={"position": k % 10}` (the ten
positions in turn).
Because every reset is seeded from (seed, trial), a resumed run sees the same situations as an uninterrupted one.
metrics.csv's `situation` is the position, else the reset seed, or -1 where the env cannot apply it (`DmEnvAdapter`).

Run folder: config.json (first), metrics.csv (one row per episode), checkpoint.{npz,json} (every trial, atomic),
policy.{npz,json} (at the end), summary.json (at the end).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import time
import zipfile
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from imitq import atomic
from imitq.agent import Agent, AgentConfig
from imitq.callbacks import Callback, checked
from imitq.config import SCORING_POSITIONS, SUCCESS_WINDOW, TRIALS
from imitq.envs import MACRO_ACTION_S, adapt
from imitq.features import StateSpec
from imitq.replay import Episode
from imitq.words import count
from robosapien_io.args import SEED_MAX  # the envs' 32-bit RandomState bound, the CLI's --seed range too

TRAINING_ID = "tasks:RoboSapien/Training-v0"
SCORING_ID = "tasks:RoboSapien/ScoringTest-v0"
METRICS_FIELDS = ("trial", "kind", "episode", "situation", "outcome", "return", "actions", "duration_s",
                  "success_rate", "mean_success_duration_s", "training_success_rate", "teacher_in_memory")


@dataclass
class ExperimentConfig:
    agent: AgentConfig
    trials: int = TRIALS
    seed: int = 0
    window: int = SUCCESS_WINDOW
    duration_window: int = 50
    train_env: str = TRAINING_ID
    test_env: str = SCORING_ID
    scoring_positions: int = SCORING_POSITIONS  # 0: reset the scoring env without a position option
    max_steps: int = 1000  # safety cap; the envs themselves time out after 300 s (84 actions)
    teacher_data: str | None = None  # the teacher dataset of setups ii and iv; None for i and iii, whatever is given
    env_kwargs: dict = field(default_factory=dict)
    label: str = ""
    # True: the run is on a real robot (`imitq train --robot`), whose envs the caller passes in, so that a resume in
    # the simulation (or the reverse) is refused like any other change. None: not recorded (a run folder written
    # before the field), which a resume accepts either way.
    robot: bool | None = False
    # The SHA-256 of the teacher episodes the run learns from (`teacher_digest`), set by run_experiment: a resume
    # whose teacher was re-recorded since is refused, and one whose teacher was only moved or copied is not. None: no
    # teacher is used (setups i, iii), or a folder from before the field, whose teacher is known by its path only.
    teacher_digest: str | None = None

    def __post_init__(self) -> None:
        # Each count checked for its type too: 1.5 would run as 1 while config.json recorded 1.5, "3" would be stored
        # as a string, True would run as 1, and a negative seed would fail deep inside numpy, naming no field.
        for name, low, high in (("seed", 0, SEED_MAX), ("trials", 0, None), ("window", 1, None),
                                ("duration_window", 1, None), ("scoring_positions", 0, None), ("max_steps", 1, None)):
            setattr(self, name, _whole(name, getattr(self, name), low, high))
        if not self.agent.needs_teacher:  # a grid hands every run its teacher: config.json names only one it learns from
            self.teacher_data = None

    def to_json(self) -> dict:
        d = asdict(self)
        d["agent"] = self.agent.to_json()
        return d

    @classmethod
    def from_json(cls, d: dict) -> ExperimentConfig:
        d = dict(d)
        d["agent"] = AgentConfig.from_json(d["agent"])
        d.setdefault("robot", None)  # a folder from before the field: where it ran is unknown
        return cls(**d)


def _whole(name: str, value: Any, low: int, high: int | None) -> int:
    """`value` as a plain int in [low, high] (high None: no upper bound), or ValueError naming the field."""
    bounds = f"in [{low}, {high}]" if high is not None else f">= {low}"
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be a whole number {bounds}, got {value!r} ({type(value).__name__})")
    if value < low or (high is not None and value > high):
        raise ValueError(f"{name} must be {bounds}, got {value!r}")
    return int(value)  # a numpy integer as a plain one, which config.json can hold


# The seed streams: every stochastic part of a run draws from derive_seed(seed, index, stream), one stream each.
TRAINING, SCORING, AGENT, EVALUATION, TEACHER = range(5)


def derive_seed(seed: int, index: int, stream: int) -> int:
    """The seed of item `index` (a trial, an episode, an attempt) of `stream` under a run's `seed`.

    Always three parts: SeedSequence pads its entropy with zeros, so a shorter (seed, 2) would be (seed, 2, TRAINING)."""
    return int(np.random.SeedSequence([int(seed), int(index), int(stream)]).generate_state(1, np.uint32)[0])


def teacher_digest(episodes: Sequence[Episode]) -> str:
    """The SHA-256 of teacher episodes as the learner reads them (states, actions, rewards, terminal flag and outcome
    of each, in order): the same for a dataset moved or copied, another for one re-recorded."""
    h = hashlib.sha256()
    for ep in episodes:
        for a in (ep.states, ep.actions, ep.rewards):
            a = np.ascontiguousarray(a)
            h.update(f"{a.dtype.str}{a.shape};".encode())
            h.update(a.tobytes())
        h.update(f"{bool(ep.terminal)};{ep.outcome or ''}|".encode())
    return h.hexdigest()


def undefined_as_null(value: float) -> float | None:
    """A mean over nothing (NaN) as None, so summary.json and `evaluate --json` are strict JSON (null), which every
    JSON reader accepts; Python's NaN token is refused by JavaScript, jq and most others."""
    return value if math.isfinite(value) else None


def strict_json(record: dict, **dumps_kw: Any) -> str:
    """`record` as strict JSON, its top-level NaN means null (`undefined_as_null`): `evaluate --json`, a sweep's lines."""
    return json.dumps({k: undefined_as_null(v) if isinstance(v, float) else v for k, v in record.items()},
                      allow_nan=False, **dumps_kw)


def _call(callbacks: Sequence[Callback], name: str, *args: Any) -> None:
    for cb in callbacks:
        getattr(cb, name)(*args)


@dataclass
class EpisodeResult:
    episode: Episode
    outcome: str
    ret: float
    n_actions: int
    duration_s: float
    env_s: float


def run_episode(env, choose: Callable[[np.ndarray], int], *, seed: int | None = None, options: dict | None = None,
                max_steps: int = 1000, on_begin: Callable[[np.ndarray], None] | None = None,
                on_transition: Callable[[int, float, np.ndarray, bool], None] | None = None,
                callbacks: Sequence[Callback] = (), raw_env: Any = None) -> EpisodeResult:
    """Run one episode with `choose(state) -> action`; times the env separately (reset + step = physics)."""
    callbacks = checked(callbacks)
    t0 = time.perf_counter()
    s = env.reset(seed=seed, options=options)
    env_s = time.perf_counter() - t0
    if on_begin is not None:
        on_begin(s)
    states, actions, rewards = [s], [], []
    outcome, sim_time, terminated = None, None, False
    for _ in range(max_steps):
        a = int(choose(s))
        t0 = time.perf_counter()
        r = env.step(a)
        env_s += time.perf_counter() - t0
        _call(callbacks, "on_step", raw_env, a, r.reward, r.info)
        if on_transition is not None:
            on_transition(a, r.reward, r.state, r.terminated)
        states.append(r.state)
        actions.append(a)
        rewards.append(r.reward)
        s = r.state
        if r.sim_time is not None:
            sim_time = r.sim_time
        if r.done:
            outcome, terminated = r.outcome or ("timeout" if r.truncated else "failure"), r.terminated
            break
    else:
        outcome = "timeout"
    duration = sim_time if sim_time is not None else len(actions) * MACRO_ACTION_S
    ep = Episode(np.stack(states), np.array(actions, dtype=np.int64), np.array(rewards), terminated, outcome=outcome)
    return EpisodeResult(ep, outcome, float(np.sum(rewards)), len(actions), float(duration), env_s)


class _Progress:
    """Windows of the two criteria, as plain lists so they checkpoint as JSON."""

    def __init__(self, window: int, duration_window: int):
        self.scoring = deque([False] * window, maxlen=window)
        self.training = deque([False] * window, maxlen=window)
        self.durations: deque[float] = deque(maxlen=duration_window)

    def add(self, kind: str, outcome: str, duration: float) -> None:
        ok = outcome == "success"
        (self.scoring if kind == "scoring" else self.training).append(ok)
        if kind == "scoring" and ok:
            self.durations.append(duration)

    @property
    def success_rate(self) -> float:
        return sum(self.scoring) / len(self.scoring)

    @property
    def training_success_rate(self) -> float:
        return sum(self.training) / len(self.training)

    @property
    def mean_success_duration(self) -> float:
        return float(np.mean(self.durations)) if self.durations else math.nan

    def to_json(self) -> dict:
        return {"scoring": list(self.scoring), "training": list(self.training), "durations": list(self.durations)}

    def load(self, d: dict) -> None:
        self.scoring.extend(bool(x) for x in d["scoring"])
        self.training.extend(bool(x) for x in d["training"])
        self.durations.extend(float(x) for x in d["durations"])


def _load_rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


_CHECKPOINT_META = "checkpoint_meta"  # the key of checkpoint.json's content inside checkpoint.npz


def _load_checkpoint(run_dir: Path) -> tuple[dict, dict[str, np.ndarray], list[dict]]:
    """The checkpoint's metadata and arrays, and the metrics rows of the trials it completed; ValueError naming the
    folder when any of them cannot be read."""
    ck_npz = run_dir / "checkpoint.npz"
    try:
        with np.load(ck_npz, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        # The metadata inside the npz came from the same atomic write as the weights. checkpoint.json (written after
        # it, for people and tools) is read only for checkpoints that predate the embedded copy.
        meta = (json.loads(str(arrays.pop(_CHECKPOINT_META))) if _CHECKPOINT_META in arrays
                else json.loads((run_dir / "checkpoint.json").read_text()))
        missing = {"trials_done", "agent", "progress"} - set(meta) if isinstance(meta, dict) else {"a JSON object"}
        if missing:
            raise KeyError(f"expected {', '.join(sorted(missing))}")
        done = int(meta["trials_done"])
        rows = [r for r in _load_rows(run_dir / "metrics.csv") if int(r["trial"]) < done]
        _check_rows(rows, done)
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{run_dir}: cannot resume, unreadable checkpoint or metrics ({exc}); "
                         "start the run in a new folder") from exc
    return meta, arrays, rows


_NUMERIC_FIELDS = ("return", "actions", "duration_s", "success_rate", "mean_success_duration_s",
                   "training_success_rate", "teacher_in_memory")


def _check_rows(rows: list[dict], done: int) -> None:
    """ValueError unless `rows` are the two complete episodes of each of trials 0..done-1, in order. A resume carries
    these rows on: a truncated, emptied or edited metrics.csv would otherwise become part of the finished run."""
    if len(rows) != 2 * done:
        raise ValueError(f"metrics.csv holds {count(len(rows), 'episode')} of the {2 * done} the checkpoint's "
                         f"{count(done, 'trial')} played")
    for i, row in enumerate(rows):
        expected = {"trial": str(i // 2), "kind": ("training", "scoring")[i % 2], "episode": str(i)}
        if None in row or any(row.get(k) is None for k in METRICS_FIELDS):  # a cut row, or one with extra cells
            raise ValueError(f"metrics.csv row {i + 1} is incomplete")
        if any(row[k] != v for k, v in expected.items()):
            raise ValueError(f"metrics.csv row {i + 1} is not episode {i} (trial {i // 2}, {expected['kind']})")
        for k in _NUMERIC_FIELDS:
            try:
                float(row[k])
            except ValueError:  # a cell cut short or emptied
                raise ValueError(f"metrics.csv row {i + 1}: {k} is not a number ({row[k]!r})") from None


def _has_checkpoint(run_dir: Path) -> bool:
    return (run_dir / "checkpoint.npz").is_file() or (run_dir / "checkpoint.json").is_file()


def _holds_run(run_dir: Path) -> bool:
    """Whether `run_dir` holds (part of) a run: its config.json, a checkpoint or metrics.csv."""
    return (run_dir / "config.json").exists() or _has_checkpoint(run_dir) or (run_dir / "metrics.csv").exists()


def _played_past_first_trial(run_dir: Path) -> bool:
    """Whether metrics.csv holds more than trial 0's rows, or cannot be read. Trial 0's rows alone are what a crash
    before the first checkpoint leaves (metrics are written first), and a resume plays that trial again; more mean the
    checkpoint went missing."""
    try:
        return len(_load_rows(run_dir / "metrics.csv")) > 2
    except FileNotFoundError:
        return False
    except (OSError, ValueError, csv.Error):  # unreadable: it may hold any number of trials, so count it as played
        return True


def completed_rows(run_dir: Path) -> list[dict]:
    """The metrics.csv rows of the trials the run folder's checkpoint says are done: none for a new run (no
    checkpoint); ValueError naming the folder for one that cannot be read."""
    return _load_checkpoint(run_dir)[2] if _has_checkpoint(run_dir) else []


def read_config(cfg_path: Path) -> ExperimentConfig:
    """A run folder's config.json, through the dataclass, so options added since the run started are at their
    defaults. Raises ValueError (one line) where it cannot be read."""
    try:
        data = json.loads(cfg_path.read_text())
        if not isinstance(data, dict):
            raise TypeError(f"expected a JSON object, got {type(data).__name__}")
        return ExperimentConfig.from_json(data)
    except KeyError as exc:
        raise ValueError(f"{cfg_path}: unreadable run configuration (no field {exc})") from exc
    except (OSError, TypeError, ValueError) as exc:
        raise ValueError(f"{cfg_path}: unreadable run configuration ({exc})") from exc


def config_differences(cfg_path: Path, cfg_json: dict) -> dict[str, tuple[Any, Any]]:
    """{dotted path: (the folder's value, the asked value)} of the fields, `trials` aside (and `robot` where the
    folder did not record it), in which the run configuration at `cfg_path` differs from `cfg_json`.

    The teacher is compared only where either run learns from one (setups ii, iv): by `teacher_digest` where both
    record it, so a teacher moved or copied (a grid copied elsewhere) still resumes; by the `teacher_data` path where
    one does not (a folder from before the digest, or a caller that has not read the teacher)."""
    folder = read_config(cfg_path)
    old = folder.to_json()
    ignored = {"trials"} | ({"robot"} if old["robot"] is None else set())
    if not (folder.agent.needs_teacher or AgentConfig.from_json(cfg_json["agent"]).needs_teacher):
        ignored |= {"teacher_data", "teacher_digest"}
    elif old.get("teacher_digest") is not None and cfg_json.get("teacher_digest") is not None:
        ignored |= {"teacher_data"}
    else:
        ignored |= {"teacher_digest"}

    def leaves(a: Any, b: Any, path: str) -> list[tuple[str, tuple[Any, Any]]]:
        if isinstance(a, dict) and isinstance(b, dict):
            return [d for k in sorted(set(a) | set(b)) for d in leaves(a.get(k), b.get(k), f"{path}.{k}" if path else k)]
        return [] if a == b else [(path, (a, b))]

    return dict(leaves({k: v for k, v in old.items() if k not in ignored},
                       {k: v for k, v in cfg_json.items() if k not in ignored}, ""))


def described(differences: dict[str, tuple[Any, Any]]) -> str:
    """`config_differences` in words, "path (OLD in the folder, NEW asked); ...", so that a message says which option
    to change."""
    return "; ".join(f"teacher_data (the teacher dataset changed since the run began: its episodes' SHA-256 was "
                     f"{a[:12]}..., now {b[:12]}...)" if path == "teacher_digest"
                     else f"{path} ({a!r} in the folder, {b!r} asked)" for path, (a, b) in differences.items())


class ResumeRefused(ValueError):
    """A resume into a folder whose run has another configuration. `differences` is `config_differences`'s, for a
    caller that says in its own terms what to change (the command line names its flags)."""

    def __init__(self, cfg_path: Path, differences: dict[str, tuple[Any, Any]]):
        self.cfg_path, self.differences = cfg_path, differences
        super().__init__(f"{cfg_path}: cannot resume, the configuration differs in {described(differences)}")


class Diverged(ValueError):
    """The weights became NaN or inf in `trial`: the run stops before that trial is written, so the folder keeps its
    last finite checkpoint."""

    def __init__(self, run_dir: Path, trial: int, agent: AgentConfig):
        self.run_dir, self.trial = run_dir, trial
        super().__init__(f"{run_dir}: the weights became non-finite (NaN or inf) in trial {trial} (eta {agent.eta:g}, "
                         f"gamma {agent.gamma:g}), so the run stopped; the folder keeps {count(trial, 'completed trial')}")


class RunExists(FileExistsError):
    """A new run asked into a folder that holds one already; `run_dir` for a caller's own wording of what to do."""

    def __init__(self, run_dir: Path):
        self.run_dir = run_dir
        super().__init__(f"{run_dir} already holds a run; pass resume=True or choose a new folder")


def situation_of(env: Any, seed: int | None, options: dict | None) -> int | None:
    """What a metrics row logs as an episode's situation: the scoring position, else the reset seed; -1 where the
    adapted env cannot apply it (a dm_env without a seedable task, see `DmEnvAdapter`), so a row never names a
    situation that was not played."""
    if options is not None and "position" in options:
        return int(options["position"]) if getattr(env, "positions_reach_env", True) else -1
    if seed is None:
        return None
    return int(seed) if getattr(env, "seeds_reach_env", True) else -1


def _env_name(given: Any, env_id: str) -> str:
    """What a policy file records as its environment: the gymnasium id, or the class of an env object given."""
    return env_id if given is None else type(getattr(given, "env", given)).__name__


def check_run_folder(run_dir: str | Path) -> None:
    """FileExistsError where `run_dir` can hold no run: a file, or a teacher dataset's folder (`imitq teach --out`
    replaces such a folder whole: the run would go with it). A caller that writes beside the run (a --rerun
    recording) asks first, since its file would make the folder no longer a dataset's alone."""
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise FileExistsError(f"{run_dir} is a file, not a run folder; choose a new folder")
    from imitq.dataset import holds_only_a_dataset

    if holds_only_a_dataset(run_dir):
        raise FileExistsError(f"{run_dir} holds a teacher dataset (imitq teach); a run needs a folder of its own")


LOCK_FILE = ".lock"  # in a run folder: held (flock) by the process writing the run, for its lifetime


class RunLocked(FileExistsError):
    """Another process is writing the run in `run_dir` (it holds the folder's lock)."""

    def __init__(self, run_dir: Path, detail: str = "is writing this run"):
        self.run_dir = run_dir
        super().__init__(f"{run_dir}: another process {detail}; wait for it to end, or choose another folder")


class _RunLock:
    """An advisory lock on a run folder (`fcntl.flock` on its LOCK_FILE, holding the writer's pid): a second writer
    is refused instead of interleaving its trials with the first's. The system releases it when the process ends,
    however it ends, so a killed run resumes. Where `fcntl` or the file system offers no lock (Windows, some network
    file systems), runs are not locked."""

    def __init__(self) -> None:
        self.fd: int | None = None

    def acquire(self, run_dir: Path) -> None:
        try:
            import fcntl  # POSIX only
        except ImportError:
            return
        if self.fd is not None:
            return
        try:
            fd = os.open(run_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)  # the umask applies
        except OSError:
            return  # a folder that takes no file: the run's own writes say why
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode("ascii", "replace").strip()
            os.close(fd)
            raise RunLocked(run_dir, f"(pid {holder}) is writing this run" if holder.isdigit() else
                            "is writing this run") from None
        except OSError:  # no locks here
            os.close(fd)
            return
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the file releases its lock
            self.fd = None


def run_experiment(config: ExperimentConfig, run_dir: str | Path, spec: StateSpec, *, train_env: Any = None,
                   test_env: Any = None, teacher: Sequence[Episode] | None = None, callbacks: Sequence[Callback] = (),
                   resume: bool = False, progress: bool = False) -> dict:
    """Run (or resume) one learning run; returns the summary also written to summary.json. The run folder is locked
    for the call (`_RunLock`): a second process writing the same run is refused (RunLocked)."""
    lock = _RunLock()
    try:
        return _run_experiment(config, Path(run_dir), spec, lock, train_env=train_env, test_env=test_env,
                               teacher=teacher, callbacks=callbacks, resume=resume, progress=progress)
    finally:
        lock.release()


def _run_experiment(config: ExperimentConfig, run_dir: Path, spec: StateSpec, lock: _RunLock, *, train_env: Any,
                    test_env: Any, teacher: Sequence[Episode] | None, callbacks: Sequence[Callback], resume: bool,
                    progress: bool) -> dict:
    callbacks = checked(callbacks)
    if config.robot and (train_env is None or test_env is None):
        raise ValueError("the configuration says the run is on a robot: pass its train_env and test_env "
                         "(imitq train --robot URL)")
    check_run_folder(run_dir)
    existed = _holds_run(run_dir)
    if existed:  # locked before its files are read, so that what they say holds until this run ends
        lock.acquire(run_dir)
    # Everything that can refuse the run (teacher data, folder, envs, checkpoint) is checked before the folder and its
    # config.json are written: a config left by a failed start would make the corrected command's --resume refuse it
    # as a different configuration.
    if teacher is None and config.agent.needs_teacher:
        if not config.teacher_data:
            raise ValueError(f"setup {config.agent.setup} needs teacher episodes: give teacher_data (--teacher-data)")
        from imitq.dataset import load_teacher_episodes

        teacher = load_teacher_episodes(config.teacher_data, state_dim=spec.dim)
    config = replace(config, teacher_digest=teacher_digest(teacher) if config.agent.needs_teacher else None)
    cfg_json = config.to_json()
    cfg_path = run_dir / "config.json"
    ck_json, ck_npz = run_dir / "checkpoint.json", run_dir / "checkpoint.npz"
    if resume and cfg_path.is_file():
        differences = config_differences(cfg_path, cfg_json)
        if differences:
            raise ResumeRefused(cfg_path, differences)
    elif resume and _has_checkpoint(run_dir):  # nothing would say which configuration the checkpoint was trained under
        raise ValueError(f"{run_dir}: cannot resume, the checkpoint has no config.json beside it; "
                         "start the run in a new folder")
    if resume and not _has_checkpoint(run_dir) and _played_past_first_trial(run_dir):
        raise ValueError(f"{run_dir}: cannot resume, its checkpoint is missing and its metrics.csv shows trials "
                         "played (or cannot be read): resuming would play them again; restore checkpoint.npz or start "
                         "in a new folder")
    if not resume and existed:  # config.json alone too: a run killed in its first trial (a run started since is
        # refused under the lock, below)
        raise RunExists(run_dir)

    train = adapt(train_env if train_env is not None else config.train_env, **config.env_kwargs)
    test = adapt(test_env if test_env is not None else config.test_env, **config.env_kwargs)
    agent = Agent(spec, config.agent, teacher or (), seed=derive_seed(config.seed, 0, AGENT), n_actions=train.n_actions)
    prog = _Progress(config.window, config.duration_window)
    rows: list[dict] = []
    start_trial = 0
    if resume and _has_checkpoint(run_dir):
        meta, arrays, rows = _load_checkpoint(run_dir)
        start_trial = int(meta["trials_done"])
        if start_trial > config.trials:
            raise ValueError(f"{run_dir}: cannot resume to {count(config.trials, 'trial')}, the run has done {start_trial} "
                             "already; ask for at least that many, or choose a new folder")
        try:
            agent.load_state_dict(arrays, meta["agent"])
            prog.load(meta["progress"])
        except (IndexError, KeyError, TypeError) as exc:  # e.g. a teacher episode the dataset no longer holds
            raise ValueError(f"{run_dir}: cannot resume, the checkpoint does not fit this run's agent or teacher "
                             f"data ({type(exc).__name__}: {exc})") from exc
    policy = all((run_dir / name).is_file() for name in ("policy.json", "policy.npz"))
    if start_trial == config.trials and policy and (done := finished_summary(run_dir, config.trials)) is not None:
        return done  # finished: its summary (and the timing of the calls that ran it) stays as it was written
    atomic.make_folder(run_dir, "run folder")
    if not existed:  # no run there before: another process may have started one since the checks above
        lock.acquire(run_dir)
        if _holds_run(run_dir):
            raise RunLocked(run_dir, "started a run in this folder meanwhile")
    if resume:  # a process killed mid-write leaves its temporary file, which nothing else removes
        atomic.remove_leftovers(run_dir)
    atomic.write_json(cfg_path, cfg_json)

    _call(callbacks, "on_run_start", cfg_json, run_dir)
    timing = {"env_s": 0.0, "learner_s": 0.0, "total_s": 0.0, "episodes": 0, "actions": 0}
    t_run = time.perf_counter()
    trials = range(start_trial, config.trials)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.trials, initial=start_trial, desc=config.label or f"setup {config.agent.setup}",
                   unit="trial", leave=False)
    try:
        for trial in trials:
            for j, (kind, env) in enumerate((("training", train), ("scoring", test))):
                ep_index = 2 * trial + j
                if kind == "training":
                    seed, options = derive_seed(config.seed, trial, TRAINING), None
                else:
                    seed = derive_seed(config.seed, trial, SCORING)
                    options = {"position": trial % config.scoring_positions} if config.scoring_positions else None
                situation = situation_of(env, seed, options)
                _call(callbacks, "on_episode_start", trial, kind, ep_index, env.env)
                t0 = time.perf_counter()
                res = run_episode(env, lambda s: agent.act(), seed=seed, options=options,
                                  max_steps=config.max_steps,
                                  on_begin=agent.begin_episode, on_transition=agent.observe, callbacks=callbacks,
                                  raw_env=env.env)
                agent.end_episode(res.episode.terminal, res.outcome, meta={"trial": trial, "kind": kind})
                wall = time.perf_counter() - t0
                timing["env_s"] += res.env_s
                timing["learner_s"] += wall - res.env_s
                timing["episodes"] += 1
                timing["actions"] += res.n_actions
                prog.add(kind, res.outcome, res.duration_s)
                rows.append({
                    "trial": trial, "kind": kind, "episode": ep_index,
                    "situation": situation, "outcome": res.outcome,
                    "return": f"{res.ret:.6g}", "actions": res.n_actions, "duration_s": f"{res.duration_s:.6g}",
                    "success_rate": f"{prog.success_rate:.6g}",
                    "mean_success_duration_s": f"{prog.mean_success_duration:.6g}",
                    "training_success_rate": f"{prog.training_success_rate:.6g}",
                    "teacher_in_memory": agent.memory.count("teacher"),
                })
                _call(callbacks, "on_episode_end", trial, kind, ep_index, res.outcome, res.ret, res.n_actions,
                      res.duration_s, prog.success_rate)
            if not np.all(np.isfinite(agent.q.W)):  # not written: a resume would go on from NaN or inf weights
                raise Diverged(run_dir, trial, config.agent)
            # metrics first, then the checkpoint that says they are complete: a crash in between only repeats a trial
            atomic.write_csv(run_dir / "metrics.csv", METRICS_FIELDS, rows)
            arrays, ameta = agent.state_dict()
            meta = {"trials_done": trial + 1, "agent": ameta, "progress": prog.to_json()}
            # The metadata goes inside the npz too: weights, RNG, memory and progress then come from one atomic write,
            # and a crash between the two files cannot resume one trial's weights with another's RNG and memory.
            atomic.write_npz(ck_npz, {**arrays, _CHECKPOINT_META: np.array(json.dumps(meta))})
            atomic.write_json(ck_json, meta)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(success=f"{prog.success_rate:.2f}")
    finally:
        if bar is not None:
            bar.close()
        _call(callbacks, "on_run_end")
    if not rows:
        atomic.write_csv(run_dir / "metrics.csv", METRICS_FIELDS, rows)
    timing["total_s"] = time.perf_counter() - t_run
    from imitq.policy import save_policy

    save_policy(run_dir / "policy", agent.q, config.agent.gamma,
                info={"setup": config.agent.setup, "seed": config.seed, "trials": config.trials,
                      "trained_on": {"train_env": _env_name(train_env, config.train_env),
                                     "test_env": _env_name(test_env, config.test_env),
                                     "env_kwargs": config.env_kwargs}})
    summary = {
        "trials": config.trials, "setup": config.agent.setup, "gamma": config.agent.gamma, "seed": config.seed,
        "final_success_rate": prog.success_rate, "mean_success_duration_s": undefined_as_null(prog.mean_success_duration),
        "replayed_transitions": agent.replayed_transitions, "timing": timing,
        "resumed_from_trial": start_trial,
    }
    atomic.write_json(run_dir / "summary.json", summary)
    return summary


def evaluate_policy(env: Any, choose: Callable[[np.ndarray], int], episodes: int = SCORING_POSITIONS, *,
                    positions: int = SCORING_POSITIONS,
                    seed: int = 0, reset: Callable[[], None] | None = None, max_steps: int = 1000,
                    callbacks: Sequence[Callback] = ()) -> dict:
    """Run `episodes` greedy episodes (scoring positions 0, 1, ... in turn); success rate and mean durations."""
    callbacks = checked(callbacks)
    env = adapt(env)
    results = []
    for k in range(episodes):
        if reset is not None:
            reset()
        options = {"position": k % positions} if positions else None
        episode_seed = derive_seed(seed, k, EVALUATION)
        _call(callbacks, "on_episode_start", 0, "evaluate", k, env.env)
        r = run_episode(env, choose, seed=episode_seed, options=options, max_steps=max_steps,
                        callbacks=callbacks, raw_env=env.env)
        _call(callbacks, "on_episode_end", 0, "evaluate", k, r.outcome, r.ret, r.n_actions, r.duration_s,
              math.nan)
        # The situation as metrics.csv logs it (a training situation is its reset seed). The duration to the
        # microsecond: MuJoCo's time is a sum of float steps (233.99999999985968 for 234 s), a step is 5 ms.
        results.append({"episode": k, "situation": situation_of(env, episode_seed, options), "outcome": r.outcome,
                        "return": r.ret, "actions": r.n_actions, "duration_s": round(r.duration_s, 6)})
    succ = [r for r in results if r["outcome"] == "success"]
    return {
        "episodes": episodes,
        "success_rate": len(succ) / episodes if episodes else math.nan,
        "mean_duration_s": float(np.mean([r["duration_s"] for r in succ])) if succ else math.nan,
        "mean_duration_all_s": float(np.mean([r["duration_s"] for r in results])) if results else math.nan,
        "results": results,
    }


# -- many runs in a process pool ---------------------------------------------------------------------------------------
class ParentGone(RuntimeError):
    """A pool worker's parent (`imitq reproduce`) has died: the worker stops instead of running on unsupervised."""


class _ParentWatch(Callback):
    """Callback that stops a worker at the next episode once its parent is gone.

    Killing `reproduce` with a signal other than the terminal's Ctrl-C (which reaches the whole process group) leaves
    its spawned workers running: they would finish their run and take queued ones, and a `reproduce` started again
    would write into the same run folders at the same time. The run keeps its last checkpoint and resumes later.
    """

    def __init__(self, parent_pid: int):
        self.parent_pid = parent_pid

    def check(self) -> None:
        if os.getppid() != self.parent_pid:
            raise ParentGone(f"the parent process {self.parent_pid} is gone; stopping this worker")

    def on_episode_start(self, trial: int, kind: str, episode_index: int, env: Any) -> None:
        self.check()


def parent_watch(job: dict) -> tuple[Callback, ...]:
    """The callbacks that stop a pool job at its next episode once its parent is gone (checked at once): none for a
    job that no pool handed out (no "parent_pid": a Ray task, or one run in the calling process)."""
    if job.get("parent_pid") is None:
        return ()
    watch = _ParentWatch(job["parent_pid"])
    watch.check()
    return (watch,)


def finished_summary(run_dir: Path, trials: int) -> dict | None:
    """The summary.json of a run folder that has finished `trials` trials, or None: not finished, or no readable
    summary. The summary is written last, from the checkpoint's state, so a resume writes it again, playing no trial
    once all are done."""
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return summary if isinstance(summary, dict) and summary.get("trials") == trials else None


def run_job(job: dict) -> dict:
    """One run from plain data (picklable for a process pool): {"config", "run_dir", "spec"}, and "parent_pid" in a
    pool, whose death stops the run at its next episode; resumes if it can."""
    watch = parent_watch(job)
    os.environ.setdefault("MUJOCO_GL", "egl")
    cfg = ExperimentConfig.from_json(job["config"])
    run_dir = Path(job["run_dir"])
    cfg_path = run_dir / "config.json"
    spec = StateSpec.from_json(job["spec"])
    teacher = None
    if cfg.agent.needs_teacher and cfg.teacher_data:  # read first: a folder's teacher is compared by its digest
        from imitq.dataset import load_teacher_episodes

        teacher = load_teacher_episodes(cfg.teacher_data, state_dim=spec.dim)
        cfg = replace(cfg, teacher_digest=teacher_digest(teacher))
    if cfg_path.is_file():  # a grid names its folders by setup, gamma and seed: the rest must match to reuse one
        differences = config_differences(cfg_path, cfg.to_json())
        if differences:
            raise ValueError(f"{run_dir} holds a run whose configuration differs in {described(differences)}; "
                             "give the grid another --out, or remove the folder")
    summary = finished_summary(run_dir, cfg.trials)
    if summary is not None:
        return {"run_dir": str(run_dir), **summary, "skipped": True}
    resume = (run_dir / "config.json").is_file()
    summary = run_experiment(cfg, run_dir, spec, teacher=teacher, resume=resume, progress=False,
                             callbacks=watch)
    return {"run_dir": str(run_dir), **summary}
