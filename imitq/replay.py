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
from collections.abc import Iterable, Iterator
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


@dataclass
class EncodedEpisode:
    """An episode with the cached features of its states."""

    episode: Episode
    enc: Encoded

    @classmethod
    def build(cls, episode: Episode, q: LinearQ) -> EncodedEpisode:
        return cls(episode, q.encode(episode.states))


def reverse_replay(q: LinearQ, item: EncodedEpisode, gamma: float, eta: float) -> float:
    """Replay one stored episode in temporally inverted order; returns the sum of |TD error|."""
    ep = item.episode
    return q.update(item.enc, ep.actions, ep.rewards, ep.terminal, gamma, eta, reverse=True)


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

    def replay(self, q: LinearQ, gamma: float, eta: float) -> int:
        """Reverse-replay every stored episode, oldest first; returns the number of transitions replayed."""
        n = 0
        for it in self._items:
            reverse_replay(q, it, gamma, eta)
            n += len(it.episode)
        return n
