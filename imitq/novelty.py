"""Visit pseudo-counts over the generic features, for a count-based exploration bonus (an extension, not the paper's).

With epsilon = 0 (the paper's setups) the greedy agent explores only where generalisation happens to rank an untried
action first. Once every value it has seen has settled near -1 / (1 - gamma), that ranking is noise, and in setup iii
most seeds then dither on the spot until the time-out (see the imitq README). A bonus beta / sqrt(N(s, a) + 1) on
rarely tried state-action pairs makes the ranking systematic instead (UCB's and MBIE-EB's optimism under uncertainty;
Strehl & Littman 2008, Bellemare et al. 2016 for pseudo-counts under generalisation).

N(s, a) is read from the same generic features the Q-function uses, so it generalises the way Q does:

    C[i, head(a)] += phi_i(c(s, a))                        for each executed (s, a)
    N(s, a)       = sum_i phi_i(c(s, a)) * C[i, head(a)] / n_generic

Each generic feature's activations sum to 1, so its part of the sum interpolates the visits of the cells around
c(s, a), and dividing by the number of generic features averages them. With one-hot features N is the exact visit
count. The mirror symmetry carries over: turn_left in s counts as turn_right in mirror(s), as it is learned.
"""

from __future__ import annotations

import numpy as np

from imitq.q import HALF, Encoded, LinearQ

BONUS_MODES = ("act", "reward")  # the bonus ranks the actions when choosing only, or is a reward learned from


class VisitCounts:
    """Pseudo-counts N(s, a) of the agent's own executed actions, on the Q-function's features."""

    def __init__(self, q: LinearQ):
        self.cols, self.modes = q.cols, q.modes
        self.n_generic = q.features.n_generic
        self.C = np.zeros_like(q.W)  # same layout as the weights; the shared column 0 stays unused

    def _rows(self, enc: Encoded, t: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Active rows, activations and count column of the encoding that action a_t's head sees in state t."""
        modes = self.modes[actions]
        e = np.where(modes == HALF, enc.canon[t], modes)  # IDENTITY -> 0, MIRROR -> 1, HALF -> the canonical one
        return enc.idx[t, e], enc.act[t, e], self.cols[actions]

    def add(self, enc: Encoded, t: int, action: int) -> None:
        """Count one execution of `action` in state t of `enc`."""
        rows, act, col = self._rows(enc, np.array([t]), np.array([action]))
        np.add.at(self.C, (rows[0], col[0]), act[0])

    def counts(self, enc: Encoded, t: np.ndarray | int, actions: np.ndarray | int) -> np.ndarray:
        """N(s_t, a_t) for paired arrays of state indices and actions."""
        t, actions = np.atleast_1d(t), np.atleast_1d(np.asarray(actions, dtype=np.int64))
        rows, act, col = self._rows(enc, t, actions)
        return (act * self.C[rows, col[:, None]]).sum(axis=1) / self.n_generic

    def bonus(self, beta: float, enc: Encoded, t: np.ndarray | int, actions: np.ndarray | int) -> np.ndarray:
        """beta / sqrt(N(s_t, a_t) + 1)."""
        return beta / np.sqrt(self.counts(enc, t, actions) + 1.0)

    def action_bonus(self, beta: float, enc: Encoded, t: int = 0) -> np.ndarray:
        """The bonus of every action in state t."""
        n_actions = self.cols.shape[0]
        return self.bonus(beta, enc, np.full(n_actions, t), np.arange(n_actions))
