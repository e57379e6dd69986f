"""Teacher episodes as a local Minari dataset (arrow storage; nothing is ever downloaded).

A teacher folder DIR (what `imitq teach --out DIR` writes, `imitq train --teacher-data DIR` reads) is a Minari datasets
root holding one namespaced dataset, `robosapien/teacher-<teacher>-v0` (e.g. `robosapien/teacher-scripted-v0`):

    DIR/robosapien/namespace_metadata.json
    DIR/robosapien/teacher-scripted-v0/data/...          observations (T+1, D), actions, rewards, terminations,
                                                         truncations, infos (below); metadata.json with env_spec
                                                         (Training-v0), eval_env_spec (ScoringTest-v0), both with
                                                         the world's env_kwargs, author,
                                                         code permalink and description
    DIR/robosapien/teacher-scripted-v0/imitq_teacher.json   who taught, with which seed and options

so Minari's own tools work on it:

    MINARI_DATASETS_PATH=DIR minari list local
    MINARI_DATASETS_PATH=DIR minari show robosapien/teacher-scripted-v0
    minari.load_dataset("robosapien/teacher-scripted-v0").recover_environment()   # with MINARI_DATASETS_PATH=DIR

`infos` (one entry per observation, T+1, as Minari stores them; their own keys, not the envs' `info`): `outcome`
("success", ... on the last observation, "" before, where an env's `info` has None), and the situation the episode
started from: `situation` ("scoring" or "training"), `position` (the scoring test's ball position, -1 for a training
situation) and `reset_seed` (the reset seed, -1 if none).

Minari places datasets under `MINARI_DATASETS_PATH` (default: the user's home). That variable points at a staging folder
beside DIR only while creating; the folder is then renamed into place, so nothing is written to the home folder and an
interrupted `teach` never leaves a half-written dataset at DIR. A folder of the previous layout (DIR/data, id
`teacher-v0`) still loads.
"""

from __future__ import annotations

import importlib
import json
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from imitq import atomic
from imitq.replay import Episode

NAMESPACE = "robosapien"
INFO_FILE = "imitq_teacher.json"
AUTHOR = "robosapien-soccer"
_NONE = -1  # an int info that does not apply (arrow columns hold one type)


class TeacherDataError(ValueError):
    """A teacher dataset that cannot be used; the message names the path and the problem."""


def dataset_id(teacher: str) -> str:
    """The Minari id of a teacher's dataset, e.g. `robosapien/teacher-scripted-v0`."""
    name = "".join(c if c.isalnum() else "-" for c in str(teacher).lower()).strip("-") or "teacher"
    return f"{NAMESPACE}/teacher-{name}-v0"


def _env_spec(env_id: str | None, env_kwargs: dict | None = None):
    """The gymnasium EnvSpec of `env_id` with `env_kwargs` over its registered kwargs; a "module:Name-v0" id imports
    its module first, as gymnasium.make does. The kwargs are the teacher's world (perception, variation, ...): the
    registered spec alone would make `recover_environment()` the nominal env, not the one the episodes were played in."""
    if env_id is None:
        return None
    import dataclasses

    import gymnasium

    module, _, name = env_id.rpartition(":")
    if module:
        importlib.import_module(module)
    spec = gymnasium.spec(name)
    return dataclasses.replace(spec, kwargs={**spec.kwargs, **env_kwargs}) if env_kwargs else spec


def _code_permalink() -> str:
    from importlib import metadata

    try:
        version = metadata.version("robosapien-soccer")
    except metadata.PackageNotFoundError:
        version = "unknown"
    return f"robosapien-soccer {version}: imitq/cli.py (imitq teach), imitq/dataset.py"


def _infos(ep: Episode) -> dict[str, list]:
    # Lists, not arrays: minari's arrow storage cannot read back 1-d info arrays (an empty shape), lists it can.
    n = len(ep) + 1
    position, seed = ep.meta.get("position"), ep.meta.get("seed")
    situation = ep.meta.get("kind") or ("training" if position is None else "scoring")
    return {"outcome": [""] * (n - 1) + [ep.outcome or ""],
            "situation": [str(situation)] * n,
            "position": [_NONE if position is None else int(position)] * n,
            "reset_seed": [_NONE if seed is None else int(seed)] * n}


def holds_only_a_dataset(path: str | Path) -> bool:
    """Whether `path` is a folder that a new dataset may replace whole: it holds a teacher dataset and nothing else (a
    dataset found further down beside other entries, e.g. `logs` with a previous-layout `logs/teacher/data` and runs,
    does not count: replacing `logs` would take the runs with it)."""
    p = Path(path)
    try:
        found = _find_dataset(p)
    except TeacherDataError:
        return False
    return found == p or all(found.is_relative_to(entry) for entry in p.iterdir())


def check_replaceable(path: str | Path) -> None:
    """Raise TeacherDataError unless writing a dataset at `path` loses nothing: it is absent, an empty folder, or a
    teacher dataset and nothing else (which the new one replaces)."""
    p = Path(path)
    if p.exists() and not holds_only_a_dataset(p) and not (p.is_dir() and not any(p.iterdir())):
        what = "holds more than a teacher dataset" if has_teacher_dataset(p) else "exists and is not a teacher dataset"
        raise TeacherDataError(f"{p} {what}: not replaced (choose another path)")
    # A file above the path, or a folder that takes no new entry, would only fail the save, after the episodes were
    # recorded.
    try:
        atomic.check_writable(p, "dataset")
    except atomic.OutputPathError as e:
        raise TeacherDataError(str(e)) from None


def save_teacher_dataset(path: str | Path, episodes: Sequence[Episode], *, n_actions: int = 4,
                         description: str = "teacher episodes", info: dict | None = None,
                         env_id: str | None = None, eval_env_id: str | None = None, env_kwargs: dict | None = None,
                         author: str = AUTHOR, code_permalink: str | None = None) -> Path:
    """Write `episodes` as the Minari dataset `robosapien/teacher-<info["teacher"]>-v0` under the root `path`
    (replacing an existing one atomically). `env_id` / `eval_env_id` (gymnasium ids, e.g. the learner's training and
    scoring envs) are recorded as the dataset's env_spec and eval_env_spec, with `env_kwargs` (the keyword arguments
    the episodes' envs were made with: perception, variation, ...) in both, so `recover_environment()` makes the env
    they were played in; leave the ids None for data that no registered env reproduces (the real robot)."""
    import gymnasium
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer

    if not episodes:
        raise ValueError("no episodes to save")
    info = dict(info or {})
    teacher = str(info.get("teacher", "teacher"))
    ds_id = dataset_id(teacher)
    dim = episodes[0].states.shape[1]
    path = Path(path).resolve()
    check_replaceable(path)
    env_spec, eval_spec = _env_spec(env_id, env_kwargs), _env_spec(eval_env_id, env_kwargs)
    buffers = []
    for k, ep in enumerate(episodes):
        n = len(ep)
        term = np.zeros(n, dtype=bool)
        trunc = np.zeros(n, dtype=bool)
        if n:
            term[-1] = ep.terminal
            trunc[-1] = not ep.terminal
        buffers.append(EpisodeBuffer(id=k, seed=ep.meta.get("seed"), observations=ep.states.astype(np.float64),
                                     actions=ep.actions.astype(np.int64), rewards=ep.rewards.astype(np.float64),
                                     terminations=term, truncations=trunc, infos=_infos(ep)))
    old = os.environ.get("MINARI_DATASETS_PATH")
    try:
        with atomic.replacing_dir(path) as staging:
            os.environ["MINARI_DATASETS_PATH"] = str(staging)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # minari warns about an unset author email
                minari.create_dataset_from_buffers(
                    ds_id, buffers, env=env_spec, eval_env=eval_spec,
                    # with an env, its spaces are the dataset's (minari reads them from the env it makes)
                    observation_space=None if env_spec else gymnasium.spaces.Box(-np.inf, np.inf, (dim,), np.float64),
                    action_space=None if env_spec else gymnasium.spaces.Discrete(n_actions),
                    algorithm_name=teacher, author=author, code_permalink=code_permalink or _code_permalink(),
                    description=description, data_format="arrow",
                )
            meta = {"format": "imitq-teacher", "version": 2, "dataset_id": ds_id, "n_episodes": len(episodes),
                    "state_dim": dim, **info}
            atomic.write_json(staging / ds_id / INFO_FILE, meta)
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old
    return path


def _find_dataset(p: Path) -> Path:
    """The dataset folder (the one holding data/metadata.json) that `p` names: a teacher root, the dataset folder, or
    its data/ folder."""
    if not p.exists():
        # A teach killed between replacing_dir's two renames leaves the previous dataset aside, under this name.
        aside = sorted(p.parent.glob(f".{p.name}.*.old")) if p.name else []
        hint = f" ({aside[-1]} is the dataset a killed teach set aside: rename it to {p.name})" if aside else ""
        raise TeacherDataError(f"teacher dataset not found: {p}{hint}")
    if p.name == "data" and (p / "metadata.json").is_file():
        return p.parent
    if (p / "data" / "metadata.json").is_file():  # a dataset folder, or the previous layout (DIR/data)
        return p
    found = sorted({m.parent.parent for m in p.glob("*/*/data/metadata.json")} |
                   {m.parent.parent for m in p.glob("*/data/metadata.json")})
    if not found:
        raise TeacherDataError(f"{p}: not a Minari dataset (no <namespace>/<name>/data/metadata.json); "
                               "create one with `imitq teach`")
    if len(found) > 1:
        names = ", ".join(str(f.relative_to(p)) for f in found)
        raise TeacherDataError(f"{p}: holds several datasets ({names}); pass the one to use")
    return found[0]


def _per_episode_meta(ep: Any, legacy: list[dict], k: int) -> tuple[str | None, dict]:
    infos = getattr(ep, "infos", None) or {}
    if "outcome" in infos:  # this version: outcome and situation in the Minari infos
        outcome = str(infos["outcome"][-1]) or None
        meta: dict[str, Any] = {"kind": str(infos["situation"][0])} if "situation" in infos else {}
        for key, out in (("position", "position"), ("reset_seed", "seed")):
            v = int(infos[key][0]) if key in infos else _NONE
            if v != _NONE:
                meta[out] = v
        return outcome, meta
    meta = legacy[k] if k < len(legacy) else {}  # the previous layout: per-episode entries in imitq_teacher.json
    return meta.get("outcome"), {k2: v for k2, v in meta.items() if k2 not in ("outcome", "length")}


def has_teacher_dataset(path: str | Path) -> bool:
    """Whether `path` holds a teacher dataset that `load_teacher_episodes` can find (either layout)."""
    try:
        _find_dataset(Path(path))
    except TeacherDataError:
        return False
    return True


def teacher_conditions(path: str | Path) -> dict[str, Any] | None:
    """Where a dataset's teacher played: {"robot": URL or None, "env_kwargs": the simulation's options}, as `teach`
    recorded them, or None where its info file names neither (a dataset written elsewhere)."""
    folder = _find_dataset(Path(path))
    try:
        info = json.loads((folder / INFO_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None  # load_teacher_episodes reports a damaged info file; the conditions are only a note
    if not isinstance(info, dict) or not ({"robot", "env_kwargs"} & set(info)):
        return None
    return {"robot": info.get("robot") or None, "env_kwargs": info.get("env_kwargs") or {}}


def _info(folder: Path) -> Any:
    """The info file `teach` wrote in a dataset's folder, as parsed ({} where there is none)."""
    if not (folder / INFO_FILE).is_file():
        return {}
    try:
        return json.loads((folder / INFO_FILE).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise TeacherDataError(f"{folder / INFO_FILE}: not valid JSON ({exc})") from exc


def teacher_info(path: str | Path) -> dict[str, Any]:
    """What `teach` recorded beside the dataset at `path` (teacher, seed, robot, env_kwargs, attempts), {} where it
    recorded nothing; TeacherDataError where that cannot be read."""
    folder = _find_dataset(Path(path))
    info = _info(folder)
    if not isinstance(info, dict):
        raise TeacherDataError(f"{folder / INFO_FILE}: expected a JSON object")
    return info


def update_teacher_info(path: str | Path, **fields: Any) -> None:
    """Set `fields` in the info file `teach` wrote beside the dataset at `path` (atomically; the episodes are not
    touched): `teach --resume` marks a kept dataset complete at the count asked (`wanted`)."""
    folder = _find_dataset(Path(path))
    info = teacher_info(folder)
    atomic.write_json(folder / INFO_FILE, {**info, **fields})


def load_teacher_episodes(path: str | Path, state_dim: int | None = None, n_actions: int | None = None,
                          successful_only: bool = False) -> list[Episode]:
    """Read the teacher episodes of the dataset at `path` (the folder `teach` wrote, the dataset's folder, or its
    `data/` subfolder)."""
    p = Path(path)
    folder = _find_dataset(p)
    data = folder / "data"
    try:
        import minari

        ds = minari.MinariDataset(str(data))
        obs_space, act_space = ds.spec.observation_space, ds.spec.action_space
        raw = list(ds.iterate_episodes())
    except Exception as exc:  # minari/pyarrow raise many types for damaged files; all mean "unusable"
        raise TeacherDataError(f"{p}: cannot read the Minari dataset ({type(exc).__name__}: {exc}); re-record it "
                               "with `imitq teach --out DIR`") from exc
    shape = getattr(obs_space, "shape", None)
    if state_dim is not None and shape != (state_dim,):
        raise TeacherDataError(f"{p}: observations have shape {shape}, the learner's state has ({state_dim},)")
    if n_actions is not None and getattr(act_space, "n", None) != n_actions:
        raise TeacherDataError(f"{p}: action space {act_space}, expected Discrete({n_actions})")
    info = _info(folder)
    legacy = info.get("episodes", []) if isinstance(info, dict) else None
    if not isinstance(legacy, list) or not all(isinstance(m, dict) for m in legacy):
        raise TeacherDataError(f"{folder / INFO_FILE}: expected a JSON object whose 'episodes' (if any) is a list of "
                               "objects; re-record the dataset with `imitq teach --out DIR`")
    episodes = []
    for k, ep in enumerate(raw):
        obs = np.asarray(ep.observations, dtype=np.float64)
        n = len(ep.actions)
        if obs.ndim != 2 or obs.shape[0] != n + 1 or (state_dim is not None and obs.shape[1] != state_dim):
            raise TeacherDataError(f"{p}: episode {k} has observations {obs.shape} for {n} actions")
        if not np.all(np.isfinite(obs)):
            raise TeacherDataError(f"{p}: episode {k} has non-finite observations")
        rewards = np.asarray(ep.rewards, np.float64)
        if not np.all(np.isfinite(rewards)):  # a replay of them would make the weights NaN or inf
            raise TeacherDataError(f"{p}: episode {k} has non-finite rewards")
        actions = np.asarray(ep.actions, dtype=np.int64)
        if n_actions is not None and actions.size and (actions.min() < 0 or actions.max() >= n_actions):
            bad = sorted({int(a) for a in actions if not 0 <= a < n_actions})
            raise TeacherDataError(f"{p}: episode {k} has actions outside 0..{n_actions - 1} "
                                   f"({', '.join(map(str, bad[:5]))}{', ...' if len(bad) > 5 else ''})")
        term = np.asarray(ep.terminations, dtype=bool)
        outcome, meta = _per_episode_meta(ep, legacy, k)
        if successful_only and outcome not in (None, "success"):
            continue
        episodes.append(Episode(obs, actions, rewards,
                                bool(term[-1]) if n else False, source="teacher", outcome=outcome, meta=meta))
    if not episodes:
        raise TeacherDataError(f"{p}: the dataset holds no usable episodes")
    return episodes
