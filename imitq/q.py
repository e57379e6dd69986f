"""Linear Q-function over generic features, its gradient-descent Q-learning update, and the mirror symmetry (§2-3, §6).

Q(s, a) = sum_i phi_i(canon(s)) * theta_shared[i] + sum_i phi_i(c(s, a)) * theta_head(a)[i]

- `theta_shared` are the 140 state-only generic features (their weights are shared by all actions; they estimate the
  value of the situation and, as the paper says, "do not distinguish between the different possible next actions"):
  every action reads and updates them at one state, the canonical one of {s, mirror(s)}, so the state-only part of
  Q(s, .) is the same number for all four actions. `theta_head(a)` are the 140 features that also take the action
  into account: one weight vector per *learned* action head, read at the state that head sees, c(s, a). Both use the
  same generic features, so every input activates 2 x 140 generic features.
- Symmetry (mirroring along the field's long axis): `c(s, a)` is the state the head sees. turn_right and turn_left share
  one head, turn_left seeing mirror(s), so Q(s, turn_left) == Q(mirror(s), turn_right) exactly. walk_forward and
  walk_backward are learned on one half of the state space only: they see the *canonical* one of {s, mirror(s)}
  (the one with s[half_index] > 0; ties at 0 broken lexicographically), so Q(s, a) == Q(mirror(s), a) exactly.

Update (eq. 4, eta = 0.2 read as the step of Q itself): for a transition (s, a, r, s'),
    delta = r + gamma * max_a' Q(s', a') - Q(s, a)          (just r - Q(s, a) if s' is terminal)
    g = eta * delta / (|phi(c(s, a))|^2 + |phi(canon(s))|^2)   (the second term with shared weights)
    theta_head(a)[i] += g * phi_i(c(s, a)),   theta_shared[i] += g * phi_i(canon(s))
This is the normalised-LMS form of gradient descent: one update moves Q(s, a) by exactly eta * delta, whatever the
input, as eq. 4 does for a table. (Dividing eta by the number of active generic features instead, as tile coding
divides alpha by the number of tilings, moves Q(s, a) by eta * delta only on grid points and by about 0.35 * eta * delta
for a typical input; it started setup iv at half the successes: docs/experiments.md.) With one-hot features |phi|^2 =
1 and the update is tabular Q-learning exactly.

The hot loops are numba kernels on cached (index, activation) arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from imitq.features import FeatureSet, StateSpec

IDENTITY, MIRROR, HALF = 0, 1, 2
MODE_NAMES = {"identity": IDENTITY, "mirror": MIRROR, "half": HALF}


@dataclass(frozen=True)
class ActionMap:
    """For each action: the learned head it uses and which state the head sees (identity, mirror, or half)."""

    names: tuple[str, ...]
    heads: tuple[int, ...]
    modes: tuple[int, ...]

    def __post_init__(self) -> None:
        if not (len(self.names) == len(self.heads) == len(self.modes)) or not self.names:
            raise ValueError("ActionMap: names, heads and modes need the same non-zero length")
        if sorted(set(self.heads)) != list(range(max(self.heads) + 1)):
            raise ValueError(f"ActionMap: heads must number 0..H-1 without gaps, got {self.heads}")
        if any(m not in (IDENTITY, MIRROR, HALF) for m in self.modes):
            raise ValueError(f"ActionMap: bad mode in {self.modes}")

    @property
    def n_actions(self) -> int:
        return len(self.names)

    @property
    def n_heads(self) -> int:
        return max(self.heads) + 1

    @property
    def uses_mirror(self) -> bool:
        return any(m != IDENTITY for m in self.modes)

    @classmethod
    def plain(cls, n_actions: int) -> ActionMap:
        """No symmetry: one head per action."""
        return cls(tuple(f"a{i}" for i in range(n_actions)), tuple(range(n_actions)), (IDENTITY,) * n_actions)

    @classmethod
    def soccer(cls, symmetry: bool = True) -> ActionMap:
        """The robot's four actions in env order; with symmetry three heads (forward, backward, turn)."""
        names = ("walk_forward", "walk_backward", "turn_right", "turn_left")
        if not symmetry:
            return cls(names, (0, 1, 2, 3), (IDENTITY,) * 4)
        return cls(names, (0, 1, 2, 2), (HALF, HALF, IDENTITY, MIRROR))

    def to_json(self) -> dict:
        inv = {v: k for k, v in MODE_NAMES.items()}
        return {"names": list(self.names), "heads": list(self.heads), "modes": [inv[m] for m in self.modes]}

    @classmethod
    def from_json(cls, d: dict) -> ActionMap:
        return cls(tuple(d["names"]), tuple(int(h) for h in d["heads"]), tuple(MODE_NAMES[m] for m in d["modes"]))


@dataclass
class Encoded:
    """Cached features of a sequence of states: idx/act (T, n_enc, K) (enc 0 = s, enc 1 = mirror(s)), canon (T,)."""

    idx: np.ndarray
    act: np.ndarray
    canon: np.ndarray
    sqn: np.ndarray  # (T, n_enc) sum of squared activations of each encoding
    cross: np.ndarray  # (T,) phi(s) . phi(mirror(s)) (0 without mirroring)

    def __len__(self) -> int:
        return self.idx.shape[0]

    @classmethod
    def stack(cls, parts: list[Encoded]) -> Encoded:
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("idx", "act", "canon", "sqn", "cross")))

    @property
    def nbytes(self) -> int:
        return sum(getattr(self, f).nbytes for f in ("idx", "act", "canon", "sqn", "cross"))


@njit(cache=True)
def _sq_cross(idx, act, blocks, sqn, cross):
    """sqn[t, e] = phi_e . phi_e and cross[t] = phi_0 . phi_1 from the sparse encodings (per generic feature block)."""
    n_t, n_enc, k = idx.shape
    for t in range(n_t):
        for e in range(n_enc):
            sq = 0.0
            for i in range(k):
                sq += act[t, e, i] * act[t, e, i]
            sqn[t, e] = sq
        if n_enc == 2:
            cr = 0.0
            start = 0
            for b in blocks:
                for i in range(start, start + b):
                    for j in range(start, start + b):
                        if idx[t, 0, i] == idx[t, 1, j]:
                            cr += act[t, 0, i] * act[t, 1, j]
                start += b
            cross[t] = cr


@njit(cache=True)
def _enc_of(mode: int, canon: int) -> int:
    if mode == 0:
        return 0
    if mode == 1:
        return 1
    return canon


@njit(cache=True)
def _q_all(W, idx, act, canon, cols, modes, use_shared, sums, out):  # noqa: N803
    """Q(s, a) for every action of one state; idx/act are (n_enc, K), sums is (n_enc, C) scratch.

    Only the (encoding, column) sums some action reads are computed: the shared column at the canonical encoding
    only, and with the mirror the non-canonical encoding serves one turn action, so it needs 1 of the 4 columns. Each
    sum is accumulated in the same order whichever columns are computed, so the values do not depend on this.
    """
    n_enc, k = idx.shape
    c = W.shape[1]
    for e in range(n_enc):
        mask = 1 if (use_shared and e == canon) else 0
        for a in range(cols.shape[0]):
            if _enc_of(modes[a], canon) == e:
                mask |= 1 << cols[a]
        if c == 4 and mask == 15:  # the soccer layout (shared + 3 heads): unrolled, four independent accumulators
            s0 = s1 = s2 = s3 = 0.0
            for i in range(k):
                row = np.uint32(idx[e, i])  # unsigned: no negative-index wraparound test per access
                a = act[e, i]
                s0 += a * W[row, 0]
                s1 += a * W[row, 1]
                s2 += a * W[row, 2]
                s3 += a * W[row, 3]
            sums[e, 0], sums[e, 1], sums[e, 2], sums[e, 3] = s0, s1, s2, s3
            continue
        j0 = j1 = -1
        n_cols = 0
        for j in range(c):
            if mask & (1 << j):
                n_cols += 1
                if j0 < 0:
                    j0 = j
                else:
                    j1 = j
        if n_cols == 1:  # the non-canonical encoding's turn column
            s0 = 0.0
            for i in range(k):
                row = np.uint32(idx[e, i])  # unsigned: no negative-index wraparound test per access
                s0 += act[e, i] * W[row, j0]
            sums[e, j0] = s0
            continue
        if n_cols == 2:
            s0 = s1 = 0.0
            for i in range(k):
                row = np.uint32(idx[e, i])  # unsigned: no negative-index wraparound test per access
                a = act[e, i]
                s0 += a * W[row, j0]
                s1 += a * W[row, j1]
            sums[e, j0], sums[e, j1] = s0, s1
            continue
        for j in range(c):
            sums[e, j] = 0.0
        for i in range(k):
            row = np.uint32(idx[e, i])  # unsigned: no negative-index wraparound test per access
            a = act[e, i]
            for j in range(c):
                sums[e, j] += a * W[row, j]
    for a in range(cols.shape[0]):
        e = _enc_of(modes[a], canon)
        q = sums[e, cols[a]]
        if use_shared:
            q += sums[canon, 0]
        out[a] = q


@njit(cache=True, inline="always")
def _best(q):
    """max_a q[a], scanning in action order (the bootstrap term of every target)."""
    best = q[0]
    for a in range(1, q.shape[0]):
        if q[a] > best:
            best = q[a]
    return best


@njit(cache=True, inline="always")
def _gain(step: float, delta: float, sq: float) -> float:
    """The weight step per unit activation; `sq` is the squared norm of all the features the update moves, so the
    update moves Q(s, a) by exactly step * delta (normalised LMS)."""
    return step * delta / sq


@njit(cache=True, inline="always")
def _update(W, idx, act, col, g):  # noqa: N803
    """theta[col] += g * phi over one encoding's active pairs."""
    for i in range(idx.shape[0]):
        row = np.uint32(idx[i])
        W[row, col] += g * act[i]


@njit(cache=True)
def _replay(W, idx, act, canon, actions, rewards, terminal_last, gamma, step, cols, modes, use_shared,  # noqa: N803
            t_from, t_to, t_step):
    """Q-learning updates for transitions t = t_from, t_from + t_step, ... (excluding t_to); new TD error each.

    State t of the sequence is (idx[t], act[t], canon[t]); transition t goes from state t to state t + 1 with
    actions[t], rewards[t]; the last transition is terminal iff terminal_last. Returns the sum of |delta|.
    """
    n_actions = cols.shape[0]
    n_enc = idx.shape[1]
    k = idx.shape[2]
    sums = np.empty((n_enc, W.shape[1]))
    q_next = np.empty(n_actions)
    last = actions.shape[0] - 1
    total = 0.0
    t = t_from
    while t != t_to:
        a_t = actions[t]
        if t == last and terminal_last:
            target = rewards[t]
        else:
            _q_all(W, idx[t + 1], act[t + 1], canon[t + 1], cols, modes, use_shared, sums, q_next)
            best = _best(q_next)
            target = rewards[t] + gamma * best
        e = _enc_of(modes[a_t], canon[t])
        ce = canon[t]
        col = cols[a_t]
        q = 0.0
        qs = 0.0
        sq = 0.0
        sqs = 0.0
        for i in range(k):
            row = np.uint32(idx[t, e, i])
            q += act[t, e, i] * W[row, col]
            sq += act[t, e, i] * act[t, e, i]
        if use_shared:
            for i in range(k):
                row = np.uint32(idx[t, ce, i])
                qs += act[t, ce, i] * W[row, 0]
                sqs += act[t, ce, i] * act[t, ce, i]
        delta = target - (q + qs)
        g = _gain(step, delta, sq + sqs)
        _update(W, idx[t, e], act[t, e], col, g)
        if use_shared:
            _update(W, idx[t, ce], act[t, ce], 0, g)
        total += abs(delta)
        t += t_step
    return total


@njit(cache=True)
def _replay_reverse(W, idx, act, canon, sqn, cross, actions, rewards, terminal_last, gamma, step,  # noqa: N803
                    cols, modes, use_shared, t_from, t_to):
    """Reversed replay, transitions t_from down to t_to + 1, reusing each state's Q sums (same updates as _replay).

    The sums of state t are computed once, before its own update, and then corrected analytically for that update:
    adding g * phi_e* to a column (e* = c(s, a) for the head, canon(s) for the shared column) changes the sum of
    encoding e by g * (phi_e . phi_e*), which is sqn[t, e] for e == e* and cross[t] (phi(s) . phi(mirror(s)), cached)
    otherwise. They are then exactly the sums state t needs as
    the next state of transition t - 1, which saves one pass over the features per transition.
    """
    n_actions = cols.shape[0]
    n_enc = idx.shape[1]
    c = W.shape[1]
    cur = np.empty((n_enc, c))
    nxt = np.empty((n_enc, c))
    q_next = np.empty(n_actions)
    last = actions.shape[0] - 1
    total = 0.0
    have_next = False
    t = t_from
    while t != t_to:
        a_t = actions[t]
        if t == last and terminal_last:
            target = rewards[t]
        else:
            if not have_next:
                _q_all(W, idx[t + 1], act[t + 1], canon[t + 1], cols, modes, use_shared, nxt, q_next)
            else:
                c1 = canon[t + 1]
                for a in range(n_actions):
                    e = _enc_of(modes[a], c1)
                    q_next[a] = nxt[e, cols[a]] + (nxt[c1, 0] if use_shared else 0.0)
            best = _best(q_next)
            target = rewards[t] + gamma * best
        _q_all(W, idx[t], act[t], canon[t], cols, modes, use_shared, cur, q_next)
        e_star = _enc_of(modes[a_t], canon[t])
        ce = canon[t]
        col = cols[a_t]
        q = cur[e_star, col] + (cur[ce, 0] if use_shared else 0.0)
        delta = target - q
        g = _gain(step, delta, sqn[t, e_star] + (sqn[t, ce] if use_shared else 0.0))
        _update(W, idx[t, e_star], act[t, e_star], col, g)
        if use_shared:
            _update(W, idx[t, ce], act[t, ce], 0, g)
        for e in range(n_enc):
            cur[e, col] += g * (sqn[t, e] if e == e_star else cross[t])
            if use_shared:
                cur[e, 0] += g * (sqn[t, e] if e == ce else cross[t])
        for e in range(n_enc):
            for j in range(c):
                nxt[e, j] = cur[e, j]
        have_next = True
        total += abs(delta)
        t -= 1
    return total


class LinearQ:
    """Weights (features.size, C): column 0 the shared state-only weights (if enabled), then one column per head."""

    def __init__(self, spec: StateSpec, features: FeatureSet, action_map: ActionMap, shared: bool = True):
        if action_map.uses_mirror and not spec.has_mirror:
            raise ValueError("the action map uses the mirror symmetry but the StateSpec defines none")
        self.spec, self.features, self.action_map, self.shared = spec, features, action_map, bool(shared)
        off = 1 if self.shared else 0
        self.cols = np.array([h + off for h in action_map.heads], dtype=np.int64)
        self.modes = np.array(action_map.modes, dtype=np.int64)
        self.n_enc = 2 if action_map.uses_mirror else 1
        self.W = np.zeros((features.size, action_map.n_heads + off), dtype=np.float64)
        self._sums = np.empty((self.n_enc, self.W.shape[1]))
        if spec.has_mirror:
            h = spec.mirror_half_index
            self._order = np.array([h] + [i for i in range(spec.dim) if i != h])

    @property
    def n_actions(self) -> int:
        return self.action_map.n_actions

    def canonical_flags(self, states: np.ndarray) -> np.ndarray:
        """1 where mirror(s) is the canonical half-space representative of s, else 0 (exact, tie-free)."""
        s = np.asarray(states, dtype=np.float64)
        if not self.spec.has_mirror:
            return np.zeros(s.shape[0], dtype=np.int64)
        d = (s - self.spec.mirror(s))[:, self._order]
        nz = d != 0.0
        first = np.argmax(nz, axis=1)
        val = d[np.arange(s.shape[0]), first]
        return (val < 0.0).astype(np.int64)

    def encode(self, states: np.ndarray) -> Encoded:
        """Features of a batch of states (T, D), and of their mirror images when the action map needs them."""
        s = np.asarray(states, dtype=np.float64)
        if s.ndim == 1:
            s = s[None]
        if s.ndim != 2 or s.shape[1] != self.spec.dim:
            raise ValueError(f"expected states of shape (T, {self.spec.dim}), got {s.shape}")
        if not np.all(np.isfinite(s)):
            raise ValueError("state contains NaN or inf")
        i0, a0 = self.features.encode(s)
        if self.n_enc == 1:
            idx, act, canon = i0[:, None], a0[:, None], np.zeros(s.shape[0], dtype=np.int64)
        else:
            i1, a1 = self.features.encode(self.spec.mirror(s))
            idx, act, canon = np.stack([i0, i1], 1), np.stack([a0, a1], 1), self.canonical_flags(s)
        sqn, cross = np.empty((s.shape[0], self.n_enc)), np.zeros(s.shape[0])
        # row by row in a fixed order, so a state's cache is the same whether it was encoded alone or in a batch
        _sq_cross(idx, act, self.features.block_sizes, sqn, cross)
        return Encoded(idx, act, canon, sqn, cross)

    def q_from_encoded(self, enc: Encoded, t: int = 0) -> np.ndarray:
        out = np.empty(self.n_actions)
        _q_all(self.W, enc.idx[t], enc.act[t], int(enc.canon[t]), self.cols, self.modes, self.shared, self._sums, out)
        return out

    def q_values(self, state: np.ndarray) -> np.ndarray:
        return self.q_from_encoded(self.encode(state))

    def greedy(self, state: np.ndarray) -> int:
        """argmax_a Q(s, a), ties to the lowest action index."""
        return int(np.argmax(self.q_values(state)))

    def update(self, enc: Encoded, actions: np.ndarray, rewards: np.ndarray, terminal_last: bool, gamma: float,
               eta: float, reverse: bool = True, t_range: tuple[int, int] | None = None) -> float:
        """Q-learning over the transitions of one stored sequence (states enc[0..T], T actions); sum |delta|.

        reverse=True is the paper's reversed replay: transitions T-1 down to 0, each with a freshly computed TD error.
        `t_range=(lo, hi)` restricts to transitions lo..hi-1 (e.g. the single online transition).
        """
        actions = np.asarray(actions, dtype=np.int64)
        rewards = np.asarray(rewards, dtype=np.float64)
        n = actions.shape[0]
        if len(enc) != n + 1 or rewards.shape != (n,):
            raise ValueError(f"sequence with {n} actions needs {n + 1} states and {n} rewards")
        if n == 0:
            return 0.0
        lo, hi = t_range if t_range is not None else (0, n)
        if reverse:
            t_from, t_to, t_step = hi - 1, lo - 1, -1
            if hi - lo > 1:
                return float(_replay_reverse(self.W, enc.idx, enc.act, enc.canon, enc.sqn, enc.cross, actions, rewards,
                                             bool(terminal_last), float(gamma), float(eta), self.cols,
                                             self.modes, self.shared, t_from, t_to))
        else:
            t_from, t_to, t_step = lo, hi, 1
        return float(_replay(self.W, enc.idx, enc.act, enc.canon, actions, rewards, bool(terminal_last),
                             float(gamma), float(eta), self.cols, self.modes, self.shared,
                             t_from, t_to, t_step))
