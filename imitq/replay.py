"""Stored episodes, the episodic memory, and reversed replay (paper §5).

An episode is stored as its T + 1 states, T actions and T rewards, plus whether the last transition was terminal
(success, failure, fall: no bootstrap) or cut off (time-out: bootstrap from the last state). Its features are encoded
once when it is stored (`EncodedEpisode`), so replaying it costs only the Q evaluations and updates.

Reversed replay re-evaluates a stored episode from its last transition back to the first, computing a *new* TD error
for every transition with the current weights, exactly as if each were the actual observation (this is not an
eligibility trace, which would reuse one TD error). Going backwards carries the final reward to the first state in one
pass.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from imitq.q import Encoded, LinearQ


@dataclass
class Episode:
    """(s, a, r, s', terminal) sequences of one episode, as plain arrays."""

    states: np.ndarray  # (T + 1, D)
    actions: np.ndarray  # (T,)
    rewards: np.ndarray  # (T,)
    terminal: bool  # the last transition ended the episode (no bootstrap)
    source: str = "own"  # "own" or "teacher"
    outcome: str | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.states = np.asarray(self.states, dtype=np.float64)
        self.actions = np.asarray(self.actions, dtype=np.int64).reshape(-1)
        self.rewards = np.asarray(self.rewards, dtype=np.float64).reshape(-1)
        t = self.actions.shape[0]
        if self.states.ndim != 2 or self.states.shape[0] != t + 1 or self.rewards.shape != (t,):
            raise ValueError(
                f"episode needs T+1 states, T actions, T rewards; got states {self.states.shape}, "
                f"actions {self.actions.shape}, rewards {self.rewards.shape}"
            )
        self.terminal = bool(self.terminal)

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    def transitions(self) -> Iterator[tuple[np.ndarray, int, float, np.ndarray, bool]]:
        """(s, a, r, s', terminal) tuples in time order."""
        n = len(self)
        for t in range(n):
            yield self.states[t], int(self.actions[t]), float(self.rewards[t]), self.states[t + 1], (
                self.terminal and t == n - 1)


@dataclass
class EncodedEpisode:
    """An episode with the cached features of its states."""

    episode: Episode
    enc: Encoded

    @classmethod
    def build(cls, episode: Episode, q: LinearQ) -> EncodedEpisode:
        return cls(episode, q.encode(episode.states))


def reverse_replay(q: LinearQ, item: EncodedEpisode, gamma: float, eta: float, n_step: int = 1,
                   n_step_weight: float = 1.0, n_step_cut: bool = False, rewards: np.ndarray | None = None) -> float:
    """Replay one stored episode in temporally inverted order; returns the sum of |TD error|.

    n_step > 1 (an extension, not the paper's) bootstraps n transitions ahead, as DQfD's n-step loss: the target leans
    on a value discounted by gamma^n rather than gamma, so with a small step size a stretch that leads nowhere, such as
    a dither between two states, loses its (over)estimated value faster. `n_step_weight` < 1 mixes in the 1-step
    target, as DQfD trains on both. `n_step_cut` stops each n-step sum at the first later stored action that is not
    greedy now (tree backup with the greedy policy), so the return is the current policy's, not the stored one's.
    `rewards` replaces the stored rewards for this replay (an exploration bonus adds to them).
    """
    ep = item.episode
    r = ep.rewards if rewards is None else rewards
    if n_step == 1:
        return q.update(item.enc, ep.actions, r, ep.terminal, gamma, eta, reverse=True)
    return q.update_nstep(item.enc, ep.actions, r, ep.terminal, gamma, eta, n_step, n_step_weight, n_step_cut)


MARGIN_FORMS = ("value", "gap")


def margin_step(q: LinearQ, item: EncodedEpisode, margin: float, eta: float, form: str = "value") -> int:
    """Large-margin step on a demonstration (an extension, not in the paper; after DQfD's supervised loss).

    Q-learning on successful demonstrations alone never sees the other actions' outcomes, so the max picks whichever
    of them generalisation inflated; this keeps them below the demonstrated action a_E. For every state of the episode:

    - form "value": every action a != a_E whose value is within `margin` of Q(s, a_E) takes one full step (shared and
      head weights) of Q(s, a) towards Q(s, a_E) - margin. Lowering the shared weights lowers every action's value.
    - form "gap": DQfD's loss max_a [Q(s, a) + margin * (a != a_E)] - Q(s, a_E), whose gradient cancels on the shared
      state weights: if that max is some a* != a_E, the head of a* steps down and the head of a_E up, each by half the
      violation, and the state value is left alone.

    Returns the number of steps taken.
    """
    if form not in MARGIN_FORMS:
        raise ValueError(f"margin form must be one of {MARGIN_FORMS}, got {form!r}")
    ep, enc = item.episode, item.enc
    steps = 0
    for t in range(len(ep)):
        qa = q.q_from_encoded(enc, t)
        a_e = int(ep.actions[t])
        if form == "gap":
            lifted = qa + margin
            lifted[a_e] = qa[a_e]
            a_star = int(np.argmax(lifted))
            if a_star != a_e and lifted[a_star] > qa[a_e]:
                violation = float(lifted[a_star] - qa[a_e])
                q.step_head(enc, t, a_star, -0.5 * violation, eta)
                q.step_head(enc, t, a_e, 0.5 * violation, eta)
                steps += 1
            continue
        for a in range(q.n_actions):
            if a != a_e and qa[a] > qa[a_e] - margin:
                q.step_towards(enc, t, a, float(qa[a_e] - margin), eta)
                steps += 1
    return steps


class EpisodeMemory:
    """FIFO memory of encoded episodes: storing beyond `capacity` drops the oldest (teacher or own alike)."""

    def __init__(self, capacity: int):
        if capacity < 1:
            raise ValueError(f"memory capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self._items: deque[EncodedEpisode] = deque(maxlen=self.capacity)

    def add(self, item: EncodedEpisode) -> None:
        self._items.append(item)

    def extend(self, items: Iterable[EncodedEpisode]) -> None:
        for it in items:
            self.add(it)

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self) -> Iterator[EncodedEpisode]:
        return iter(self._items)

    def count(self, source: str) -> int:
        return sum(1 for it in self._items if it.episode.source == source)

    def replay(self, q: LinearQ, gamma: float, eta: float, n_step: int = 1, n_step_weight: float = 1.0,
               n_step_teacher: int | None = None, n_step_cut: bool = False,
               rewards_of: Callable[[EncodedEpisode], np.ndarray] | None = None) -> int:
        """Reverse-replay every stored episode, oldest first; returns the number of transitions replayed.

        Own episodes bootstrap `n_step` ahead, teacher episodes `n_step_teacher` ahead (default: `n_step` too).
        `rewards_of(item)`, if given, supplies the rewards each episode is replayed with.
        """
        n_teacher = n_step if n_step_teacher is None else n_step_teacher
        n = 0
        for it in self._items:
            reverse_replay(q, it, gamma, eta, n_teacher if it.episode.source == "teacher" else n_step, n_step_weight,
                           n_step_cut, rewards=None if rewards_of is None else rewards_of(it))
            n += len(it.episode)
        return n
