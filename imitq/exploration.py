"""A count-based exploration bonus: an extension beyond the paper, its own agent, which the base `Agent` knows nothing of.

With epsilon = 0 (the paper's setups) a greedy learner explores only where generalisation happens to rank an untried
action first. Without a teacher (setup iii), once every value it has seen settles near -1 / (1 - gamma), that ranking
is noise, and most seeds then alternate opposite actions on the spot until the time-out (README, "Results"). A bonus
beta / sqrt(N(s, a) + 1) added to every reward the agent learns from (online and in each replay) makes rarely tried
state-action pairs look better than well-tried ones, so the greedy agent tries them systematically: optimism under
uncertainty (MBIE-EB, Strehl & Littman 2008; pseudo-counts under generalisation, Bellemare et al. 2016).

N(s, a) is read from the generic features the Q-function uses, so it generalises the way Q does:

    C[i, head(a)] += phi_i(c(s, a))                        for each executed (s, a)
    N(s, a)       = sum_i phi_i(c(s, a)) * C[i, head(a)] / n_generic

Each generic feature's activations sum to 1, so its part of the sum interpolates the visits of the cells around
c(s, a), and dividing by the number of generic features averages them; with one-hot features N is the exact visit
count. The mirror symmetry carries over: turn_left in s counts as turn_right in mirror(s), as it is learned. Only the
agent's own executed actions count; a replayed teacher episode gets the bonus its pairs have under those counts.
The scoring episodes count and learn like the training ones (the paper's agent learns in both); the policy file holds
the weights alone, so the greedy policy it gives carries no bonus.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from imitq.agent import Agent
from imitq.config import AgentConfig
from imitq.features import StateSpec
from imitq.q import HALF, Encoded, LinearQ
from imitq.replay import Episode


class VisitCounts:
    """Pseudo-counts N(s, a) of executed actions, on the Q-function's features (the weights' layout)."""

    def __init__(self, q: LinearQ) -> None:
        self.cols, self.modes = q.cols, q.modes
        self.n_generic = q.features.n_generic
        self.C = np.zeros_like(q.W)  # the shared column 0, if any, stays unused: counts are per action head

    def _rows(self, enc: Encoded, t: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Active rows, activations and count column of the encoding that action a_t's head sees in state t."""
        modes = self.modes[actions]
        e = np.where(modes == HALF, enc.canon[t], modes)  # IDENTITY -> 0, MIRROR -> 1, HALF -> the canonical one
        return enc.idx[t, e], enc.act[t, e], self.cols[actions]

    def add(self, enc: Encoded, t: int, action: int) -> None:
        """Count one execution of `action` in state t of `enc`."""
        rows, act, col = self._rows(enc, np.array([t]), np.array([action]))
        np.add.at(self.C, (rows[0], col[0]), act[0])

    def counts(self, enc: Encoded, t: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """N(s_t, a_t) for paired arrays of state indices and actions."""
        t, actions = np.atleast_1d(t), np.atleast_1d(np.asarray(actions, dtype=np.int64))
        rows, act, col = self._rows(enc, t, actions)
        return (act * self.C[rows, col[:, None]]).sum(axis=1) / self.n_generic

    def bonus(self, beta: float, enc: Encoded, t: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """beta / sqrt(N(s_t, a_t) + 1)."""
        return beta / np.sqrt(self.counts(enc, t, actions) + 1.0)


class CountBonusAgent(Agent):
    """The paper's agent, learning from reward + beta / sqrt(N(s, a) + 1) (beta: `AgentConfig.count_bonus`)."""

    def __init__(self, spec: StateSpec, config: AgentConfig, teacher: Sequence[Episode] = (), seed: int = 0,
                 n_actions: int = 4, q: LinearQ | None = None) -> None:
        super().__init__(spec, config, teacher, seed=seed, n_actions=n_actions, q=q)
        if not config.count_bonus > 0.0:
            raise ValueError(f"CountBonusAgent needs count_bonus > 0, got {config.count_bonus}")
        self.visits = VisitCounts(self.q)

    def observe(self, action: int, reward: float, next_state: np.ndarray, terminal: bool) -> None:
        # Counted before its bonus is read, so a first visit earns beta / sqrt(2), not beta.
        self.visits.add(self._encs[-1], 0, action)
        super().observe(action, reward, next_state, terminal)

    def learned_rewards(self, enc: Encoded, actions: np.ndarray, rewards: np.ndarray) -> np.ndarray:
        return rewards + self.visits.bonus(self.config.count_bonus, enc, np.arange(len(actions)), actions)

    def state_dict(self) -> tuple[dict[str, np.ndarray], dict]:
        arrays, meta = super().state_dict()
        arrays["visit_counts"] = self.visits.C
        return arrays, meta

    def load_state_dict(self, arrays: dict[str, np.ndarray], meta: dict) -> None:
        super().load_state_dict(arrays, meta)
        if "visit_counts" not in arrays:
            raise ValueError("the checkpoint has no visit counts: it was written by an agent without the count bonus")
        c = np.asarray(arrays["visit_counts"], dtype=np.float64)
        if c.shape != self.visits.C.shape:
            raise ValueError(f"checkpoint visit counts have shape {c.shape}, this agent expects {self.visits.C.shape}")
        self.visits.C[...] = c


def make_agent(spec: StateSpec, config: AgentConfig, teacher: Sequence[Episode] = (), seed: int = 0,
               n_actions: int = 4) -> Agent:
    """The agent `config` asks for: the paper's, or with the count bonus when `count_bonus` > 0."""
    cls = CountBonusAgent if config.count_bonus > 0.0 else Agent
    return cls(spec, config, teacher, seed=seed, n_actions=n_actions)


__all__ = ["CountBonusAgent", "VisitCounts", "make_agent"]
