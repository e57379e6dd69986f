"""Pickle-free policy files: `<name>.npz` (the weights) + `<name>.json` (everything needed to rebuild Q).

policy.json:
    {"format": "imitq-policy", "version": 1, "npz": "policy.npz",
     "state_spec": {...}, "features": {"groups": [[dims, e], ...]}, "action_map": {...}, "shared": true,
     "gamma": 0.98, "arrays": {"W": {"shape": [F, C], "dtype": "float64", "sha256": "..."}}, "info": {...}}

The checksum is the SHA-256 of the array's C-ordered little-endian bytes. `load_policy(path)` accepts the .json, the
.npz, their common stem or the folder holding policy.json, and raises `PolicyFileError` naming the file and the problem
for a missing, truncated, corrupt or mismatched file.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from imitq import atomic
from imitq.config import AgentConfig
from imitq.declare import check_value
from imitq.features import FeatureSet, StateSpec
from imitq.q import ActionMap, LinearQ

FORMAT = "imitq-policy"
VERSION = 1


class PolicyFileError(ValueError):
    """A policy file that cannot be used; the message names the file and the problem."""


def _sha256(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<")).tobytes()).hexdigest()


_GAMMA = next(f for f in fields(AgentConfig) if f.name == "gamma")


def save_policy(path: str | Path, q: LinearQ, gamma: float, info: dict[str, Any] | None = None) -> Path:
    """Write `<stem>.npz` and `<stem>.json` atomically (npz first, so a json always points at a complete npz)."""
    p = Path(path)
    stem = p.with_suffix("") if p.suffix in (".json", ".npz") else p
    # Appended, not `with_suffix`: a stem with a dot of its own ("eta0.1") would lose what follows it.
    npz, js = stem.with_name(stem.name + ".npz"), stem.with_name(stem.name + ".json")
    W = np.ascontiguousarray(q.W, dtype=np.float64)  # noqa: N806
    atomic.write_npz(npz, {"W": W})
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "npz": npz.name,
        "state_spec": q.spec.to_json(),
        "features": q.features.to_json(),
        "action_map": q.action_map.to_json(),
        "shared": q.shared,
        "gamma": float(gamma),
        "arrays": {"W": {"shape": list(W.shape), "dtype": "float64", "sha256": _sha256(W)}},
        "info": info or {},
    }
    atomic.write_json(js, meta)
    return js


class GreedyPolicy:
    """A loaded policy: `act(state) -> int` is greedy in Q (ties to the lowest action index)."""

    def __init__(self, q: LinearQ, meta: dict, path: Path):
        self.q, self.meta, self.path = q, meta, path

    @property
    def gamma(self) -> float:
        return float(self.meta["gamma"])

    def q_values(self, state: np.ndarray) -> np.ndarray:
        return self.q.q_values(self._check(state))

    def act(self, state: np.ndarray) -> int:
        return int(np.argmax(self.q_values(state)))

    __call__ = act

    def reset(self) -> None:  # the teacher/policy protocol; a greedy Q-policy has no episode state
        pass

    def _check(self, state: np.ndarray) -> np.ndarray:
        s = np.asarray(state, dtype=np.float64).reshape(-1)
        if s.shape != (self.q.spec.dim,):
            raise ValueError(f"policy {self.path} expects a state of {self.q.spec.dim} variables, got {s.shape[0]}")
        return s


def _resolve(path: str | Path) -> Path:
    p = Path(path)
    if p.is_dir():
        p = p / "policy.json"
    elif p.suffix == ".npz":
        p = p.with_suffix(".json")
    elif p.suffix != ".json":
        p = p.with_name(p.name + ".json")  # the stem as `save_policy` took it, dots and all
    return p


def load_policy(path: str | Path) -> GreedyPolicy:
    """Load a policy written by `save_policy`; raises `PolicyFileError` on any problem."""
    js = _resolve(path)
    if not js.is_file():
        # An existing file that is neither a policy's .json nor its .npz, nor their stem, is checked first: a finished
        # run keeps its checkpoint, so a file of its folder (metrics.csv) would otherwise read as an unfinished run.
        if Path(path).is_file():
            beside = js.parent / "policy.json"
            where = (f"; give the run folder {js.parent} or its {js.parent / 'policy.npz'}" if beside.is_file()
                     else " (expected its policy.json or policy.npz, or the run folder holding them)")
            raise PolicyFileError(f"{path!s}: not an imitq policy file{where}")
        if (js.parent / "checkpoint.json").is_file() or (js.parent / "checkpoint.npz").is_file():
            # a run folder whose run stopped before its last trial: the policy is written at the end
            raise PolicyFileError(f"policy file not found: {js} (from {path!s}); the run in {js.parent} has not "
                                  "finished: `imitq train ... --resume` with its command completes it")
        raise PolicyFileError(f"policy file not found: {js} (from {path!s})")
    try:
        meta = json.loads(js.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PolicyFileError(f"{js}: not valid JSON ({exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise PolicyFileError(f"{js}: not an imitq policy (field 'format' should be {FORMAT!r})")
    if meta.get("version") != VERSION:
        raise PolicyFileError(f"{js}: unsupported policy version {meta.get('version')!r} (this imitq reads {VERSION})")
    name = meta.get("npz")
    # A bare file name, beside the json: a path would let a policy read weights from another run's folder (or from
    # anywhere), and the pair of files would no longer move or copy as one.
    if not isinstance(name, str) or name in ("", ".", "..") or Path(name).name != name or "\\" in name:
        raise PolicyFileError(f"{js}: field 'npz' must be the weights file's bare name, beside {js.name} "
                              f"(e.g. 'policy.npz'), got {name!r}")
    npz = js.parent / name
    if not npz.is_file():
        raise PolicyFileError(f"{js}: weights file {npz} is missing")
    try:
        with np.load(npz, allow_pickle=False) as z:
            W = z["W"]  # noqa: N806
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise PolicyFileError(f"{npz}: cannot read weights array 'W' ({type(exc).__name__}: {exc})") from exc
    try:
        want = meta["arrays"]["W"]
        if list(W.shape) != list(want["shape"]) or str(W.dtype) != want["dtype"]:
            raise PolicyFileError(f"{npz}: array W has shape {list(W.shape)} {W.dtype}, "
                                  f"{js.name} says {want['shape']} {want['dtype']}")
        if _sha256(W) != want["sha256"]:
            raise PolicyFileError(f"{npz}: checksum mismatch for array W (file corrupt or not the one {js.name} names)")
        # The checksum vouches for the bytes, not for the numbers: NaN or inf weights would make every Q-value NaN or
        # inf, and argmax would then pick an action without a word.
        bad = int(np.count_nonzero(~np.isfinite(W)))
        if bad:
            raise PolicyFileError(f"{npz}: array W holds {bad} non-finite value(s) (NaN or inf) of {W.size}; a "
                                  "policy's weights must be finite")
        shared = meta["shared"]
        if not isinstance(shared, bool):  # bool("no") is True: only JSON's true and false say it
            raise PolicyFileError(f"{js}: field 'shared' must be true or false, got {shared!r}")
        spec = StateSpec.from_json(meta["state_spec"])
        groups = [(tuple(d), int(e)) for d, e in meta["features"]["groups"]]
        features = FeatureSet(spec.low, spec.high, groups)
        action_map = ActionMap.from_json(meta["action_map"])
        # Compared before Q is built: the groups alone (one of a million intervals) can ask for terabytes of weights.
        need = (features.size, action_map.n_heads + int(shared))
        if W.shape != need:
            raise PolicyFileError(f"{js}: feature configuration needs weights {need}, {npz.name} has {W.shape}")
        q = LinearQ(spec, features, action_map, shared=shared)
        gamma = meta["gamma"]
        if isinstance(gamma, bool) or not isinstance(gamma, (int, float)):
            raise PolicyFileError(f"{js}: field 'gamma' must be a number, got {gamma!r}")
        check_value("gamma", _GAMMA.metadata, gamma)  # AgentConfig's declaration: ValueError naming the field
    except PolicyFileError:
        raise
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise PolicyFileError(f"{js}: bad or missing field ({type(exc).__name__}: {exc})") from exc
    q.W[...] = W
    return GreedyPolicy(q, meta, js)
