"""Generic triangular features (paper §4, eq. 5-6, Fig. 1) and the paper's feature set (§6).

A *generic feature* covers a few state dimensions. Each dimension's declared range [low, high] is split into `e` uniform
intervals with borders a_0..a_e; one triangular 1-D feature peaks on every border (e + 1 of them), its receptive field
is the two intervals around its peak, so inside the range exactly two 1-D features are active and their activations sum
to 1 (linear interpolation between adjacent weights). The n-D feature is the product of the 1-D activations (eq. 6):
(e + 1)^n features, of which every input activates the 2^n corners of its grid cell, with activations summing to 1.

Inputs outside [low, high] are clipped onto the range first (a ball "beyond" 6 m reads as 6 m), so every input, however
far out, activates the border features. At an interval border some of the 2^n returned activations are exactly 0: we
always return 2^n (index, activation) pairs so the batch arrays stay rectangular.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

import numpy as np

from imitq.declare import option, validate

# Resolutions (intervals per dimension) of the paper's feature set, which the paper leaves open. Chosen by measurement
# (docs/experiments.md, "The learner"): 8/5 beats 12/8 and 16/10 (setup iv, tuning seeds 0-9, 125 against 103 and 93
# of 200 scoring successes in trials 1-20), as it had beaten 6/4 and 10/6 on a single seed.
DEFAULT_RESOLUTION_2D = 8
DEFAULT_RESOLUTION_3D = 5
# Upper bounds of the resolutions. An n-D generic feature at resolution e has (e+1)^n weights per head, all held in
# memory and written to every trial's checkpoint: at these bounds setup iv's weight table on the soccer state is 23 MB
# (2-D at 100) and 67 MB (3-D at 30), against 0.7 MB at the defaults (W.nbytes of `imitq.agent.build_q`, 2026-12-18),
# and far finer than the resolutions measured (up to 16/10); much beyond them a run fails for memory. 1-D features
# are cheap: at their bound an interval is about a centimetre on the positions' 6 to 12 m ranges.
MAX_RESOLUTION = {1: 1000, 2: 100, 3: 30}
MAX_SUBSET_SIZE = len(MAX_RESOLUTION)  # the largest generic feature: a resolution is declared for sizes 1-3 only


@dataclass(frozen=True)
class StateSpec:
    """The observation contract, as plain data (built from `tasks.state` by the CLI, by hand in tests).

    `representations` maps a name to the state indices of one minimal representation; `mirror(s)[i] =
    mirror_sign[i] * s[mirror_perm[i]]` mirrors a state along the field's long axis, and `mirror_half_index` is a
    mirror-odd variable whose sign tells the two halves of the state space apart.
    """

    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray
    representations: dict[str, tuple[int, ...]]
    mirror_perm: np.ndarray | None = None
    mirror_sign: np.ndarray | None = None
    mirror_half_index: int | None = None

    def __post_init__(self) -> None:
        d = len(self.names)
        low = np.asarray(self.low, dtype=np.float64).reshape(-1)
        high = np.asarray(self.high, dtype=np.float64).reshape(-1)
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        if low.shape != (d,) or high.shape != (d,):
            raise ValueError(f"StateSpec: low/high must have shape ({d},), got {low.shape} and {high.shape}")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise ValueError("StateSpec: every range needs finite low < high")
        reps = {str(k): tuple(int(i) for i in v) for k, v in self.representations.items()}
        for k, v in reps.items():
            if not v or min(v) < 0 or max(v) >= d or len(set(v)) != len(v):
                raise ValueError(f"StateSpec: representation {k!r} has bad indices {v} for {d} variables")
        object.__setattr__(self, "representations", reps)
        if self.mirror_perm is not None:
            perm = np.asarray(self.mirror_perm, dtype=np.int64).reshape(-1)
            sign = np.asarray(self.mirror_sign, dtype=np.float64).reshape(-1)
            if perm.shape != (d,) or sign.shape != (d,) or sorted(perm.tolist()) != list(range(d)):
                raise ValueError("StateSpec: mirror_perm must be a permutation of range(dim) and mirror_sign (dim,)")
            if not np.all(np.abs(sign) == 1.0):
                raise ValueError("StateSpec: mirror_sign entries must be +1 or -1")
            if self.mirror_half_index is None or not 0 <= int(self.mirror_half_index) < d:
                raise ValueError("StateSpec: mirror_half_index must index a state variable when mirroring is given")
            if sign[int(self.mirror_half_index)] != -1.0:
                raise ValueError("StateSpec: the mirror_half_index variable must change sign under mirroring")
            object.__setattr__(self, "mirror_perm", perm)
            object.__setattr__(self, "mirror_sign", sign)
            object.__setattr__(self, "mirror_half_index", int(self.mirror_half_index))

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def has_mirror(self) -> bool:
        return self.mirror_perm is not None

    def mirror(self, states: np.ndarray) -> np.ndarray:
        """Mirror one state or a batch; a permutation and sign flip, so mirror(mirror(s)) == s bit for bit."""
        if self.mirror_perm is None:
            raise ValueError("StateSpec has no mirror symmetry")
        return np.asarray(states, dtype=np.float64)[..., self.mirror_perm] * self.mirror_sign

    def to_json(self) -> dict:
        return {
            "names": list(self.names),
            "low": self.low.tolist(),
            "high": self.high.tolist(),
            "representations": {k: list(v) for k, v in self.representations.items()},
            "mirror_perm": None if self.mirror_perm is None else self.mirror_perm.tolist(),
            "mirror_sign": None if self.mirror_sign is None else self.mirror_sign.tolist(),
            "mirror_half_index": self.mirror_half_index,
        }

    @classmethod
    def from_json(cls, d: dict) -> StateSpec:
        return cls(
            names=tuple(d["names"]),
            low=np.asarray(d["low"], dtype=np.float64),
            high=np.asarray(d["high"], dtype=np.float64),
            representations={k: tuple(v) for k, v in d["representations"].items()},
            mirror_perm=None if d.get("mirror_perm") is None else np.asarray(d["mirror_perm"]),
            mirror_sign=None if d.get("mirror_sign") is None else np.asarray(d["mirror_sign"]),
            mirror_half_index=d.get("mirror_half_index"),
        )


def resolution_field(n: int) -> str:
    """The FeatureConfig field holding the resolution of the generic features on `n` variables."""
    return f"resolution_{n}d"


@dataclass(frozen=True)
class FeatureConfig:
    """Which generic features to build: every `subset_sizes`-subset of every representation's variables, at the
    resolution (intervals per dimension) of its size."""

    subset_sizes: tuple[int, ...] = option((2, 3), "sizes of the variable subsets that get a generic feature, each 1 "
                                           f"to {MAX_SUBSET_SIZE} (the paper's 2 and 3)", low=1, high=MAX_SUBSET_SIZE)
    resolution_1d: int = option(8, f"intervals per dimension of 1-D generic features, at most {MAX_RESOLUTION[1]}",
                                low=1, high=MAX_RESOLUTION[1])
    resolution_2d: int = option(DEFAULT_RESOLUTION_2D, "intervals per dimension of 2-D generic features, at most "
                                f"{MAX_RESOLUTION[2]} (the weights grow as its square)", low=1, high=MAX_RESOLUTION[2])
    resolution_3d: int = option(DEFAULT_RESOLUTION_3D, "intervals per dimension of 3-D generic features, at most "
                                f"{MAX_RESOLUTION[3]} (the weights grow as its cube)", low=1, high=MAX_RESOLUTION[3])

    def __post_init__(self) -> None:
        validate(self)

    def resolution(self, n: int) -> int:
        return getattr(self, resolution_field(n))

    def to_json(self) -> dict:
        d = asdict(self)
        d["subset_sizes"] = list(self.subset_sizes)
        return d

    @classmethod
    def from_json(cls, d: dict) -> FeatureConfig:
        return cls(**{**d, "subset_sizes": tuple(int(x) for x in d["subset_sizes"])})


class FeatureSet:
    """A list of generic features laid end to end in one flat index space.

    `encode(states)` returns, for a batch (B, D), the indices (B, K) int32 and activations (B, K) float64 of the
    K = sum_g 2^{n_g} (index, activation) pairs, g over the generic features. `n_generic` is the number of generic
    features, i.e. the number of groups whose activations each sum to 1 (so the activations of one state sum to it).
    """

    def __init__(self, low: np.ndarray, high: np.ndarray, groups: list[tuple[tuple[int, ...], int]]):
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        if not groups:
            raise ValueError("FeatureSet needs at least one generic feature")
        self.groups = [(tuple(int(i) for i in dims), int(e)) for dims, e in groups]
        for dims, e in self.groups:
            if e < 1:
                raise ValueError(f"resolution must be >= 1, got {e} for dims {dims}")
            if min(dims) < 0 or max(dims) >= self.low.size:
                raise ValueError(f"generic feature dims {dims} out of range for {self.low.size} state variables")
        # Bundle generic features of equal (n, e) so one numpy pass encodes each bundle for the whole batch.
        self._bundles: list[tuple[np.ndarray, int, np.ndarray, int]] = []  # (dims (G, n), e, offsets (G,), n)
        offsets, off = [], 0
        for dims, e in self.groups:
            offsets.append(off)
            off += (e + 1) ** len(dims)
        self.size = off
        self.offsets = np.asarray(offsets, dtype=np.int64)
        keyed: dict[tuple[int, int], list[int]] = {}
        for g, (dims, e) in enumerate(self.groups):
            keyed.setdefault((len(dims), e), []).append(g)
        self._order: list[int] = []
        for (n, e), gs in keyed.items():
            self._bundles.append((np.array([self.groups[g][0] for g in gs]), e, self.offsets[gs], n))
            self._order.extend(gs)
        self.n_generic = len(self.groups)
        # sizes of the consecutive per-generic-feature blocks of an encoding row, in encode()'s column order
        self.block_sizes = np.array([2 ** n for dims, _e, _o, n in self._bundles for _ in range(dims.shape[0])],
                                    dtype=np.int64)
        self.n_active = sum(2 ** len(d) for d, _ in self.groups)

    @classmethod
    def from_spec(cls, spec: StateSpec, config: FeatureConfig | None = None) -> FeatureSet:
        """The paper's set: a generic feature on every 2- and 3-subset of each minimal representation (7 x 20 = 140)."""
        config = config or FeatureConfig()
        groups = []
        # A subset two representations share gets a generic feature in each (17 of the soccer set's 140), as the
        # paper builds them per representation; one feature per distinct subset started worse (docs/experiments.md).
        for rep in spec.representations.values():
            for n in config.subset_sizes:
                if n > len(rep):
                    raise ValueError(f"subset size {n} exceeds representation size {len(rep)}")
                groups.extend((c, config.resolution(n)) for c in itertools.combinations(rep, n))
        return cls(spec.low, spec.high, groups)

    def encode(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Active feature indices (B, K) int32 and activations (B, K) float64 for a batch of states (B, D)."""
        s = np.asarray(states, dtype=np.float64)
        if s.ndim == 1:
            s = s[None]
        if s.ndim != 2 or s.shape[1] != self.low.size:
            raise ValueError(f"expected states of shape (B, {self.low.size}), got {np.shape(states)}")
        if np.isnan(s).any():
            raise ValueError("state contains NaN")
        b = s.shape[0]
        idx_parts, act_parts = [], []
        for dims, e, offs, n in self._bundles:
            lo, hi = self.low[dims], self.high[dims]  # (G, n)
            scale = e / (hi - lo)
            # Multiplying by e/(hi-lo) (not dividing by the interval width) keeps grid points exact when hi-lo == e.
            u = np.clip((s[:, dims] - lo) * scale, 0.0, float(e))  # (B, G, n)
            k = np.minimum(np.floor(u), e - 1)
            f = u - k
            k = k.astype(np.int64)
            corners = np.array(list(itertools.product((0, 1), repeat=n)), dtype=np.int64)[:, ::-1]  # (C, n)
            strides = (e + 1) ** np.arange(n, dtype=np.int64)  # (n,)
            # index of corner c: offset + sum_j (k_j + bit_j) * (e+1)^j
            base = (k * strides).sum(-1) + offs  # (B, G)
            idx = base[..., None] + (corners * strides).sum(-1)  # (B, G, C)
            w = np.where(corners[None, None, :, :] == 1, f[:, :, None, :], 1.0 - f[:, :, None, :])  # (B, G, C, n)
            act = w.prod(-1)
            idx_parts.append(idx.reshape(b, -1))
            act_parts.append(act.reshape(b, -1))
        return np.concatenate(idx_parts, 1).astype(np.int32), np.concatenate(act_parts, 1)

    def to_json(self) -> dict:
        return {"groups": [[list(d), e] for d, e in self.groups]}


def activation_1d(x: float, b0: float, b1: float) -> float:
    """Eq. 5: the triangular activation of one 1-D feature with receptive field [b0, b1] (reference for tests)."""
    c = 0.5 * (b0 + b1)
    return 1.0 - 2.0 * abs(x - c) / (b1 - b0) if b0 <= x <= b1 else 0.0
