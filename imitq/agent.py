"""The learning agent and the paper's setups i-iv (§7.1).

Every setup learns online (one Q-learning update per executed action). After *every* episode (training and scoring
episodes alike):

- i:   nothing more.                        eta = 0.2 constant, gamma = 0.98, epsilon = 0.
- ii:  reversed replay of the 36 teacher episodes (always the same 36, in dataset order).
- iii: reversed replay of the agent's own last 36 episodes (oldest first; the episode just finished included).
- iv:  as iii, but the memory starts filled with the 36 teacher episodes. It is one FIFO of 36: every finished episode
       (a trial has two) is stored and pushes out the oldest entry, so after k trials 36 - 2k teacher episodes remain
       and from trial 18 on the memory holds own episodes only.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from imitq.config import MEMORY_SIZE, SETUPS, AgentConfig, setup_config
from imitq.features import FeatureSet, StateSpec
from imitq.q import ActionMap, Encoded, LinearQ
from imitq.replay import EncodedEpisode, Episode, EpisodeMemory, reverse_replay

__all__ = ["SETUPS", "Agent", "AgentConfig", "build_q", "setup_config"]


def build_q(spec: StateSpec, config: AgentConfig, n_actions: int = 4) -> LinearQ:
    """The Q-function of `config` for `spec`; the symmetry needs the robot's four actions and a mirrored spec."""
    features = FeatureSet.from_spec(spec, config.features)
    if config.symmetry:
        if n_actions != 4:
            raise ValueError(f"the mirror symmetry is defined for the 4 soccer actions, env has {n_actions}")
        amap = ActionMap.soccer(symmetry=True)
    else:
        amap = ActionMap.soccer(symmetry=False) if n_actions == 4 else ActionMap.plain(n_actions)
    return LinearQ(spec, features, amap, shared=config.shared_state_features)


class Agent:
    """epsilon-greedy linear Q-learner with teacher replay and episodic memory."""

    def __init__(self, spec: StateSpec, config: AgentConfig, teacher: Sequence[Episode] = (), seed: int = 0,
                 n_actions: int = 4, q: LinearQ | None = None):
        self.spec, self.config = spec, config
        self.q = q if q is not None else build_q(spec, config, n_actions)
        self.rng = np.random.default_rng(seed)
        if config.needs_teacher and not teacher:
            raise ValueError(f"setup {config.setup} needs teacher episodes, none given")
        # The paper's 36 teacher episodes: a larger dataset gives its first 36, so ii replays the same episodes that
        # iv's memory starts with (a smaller one gives all it has)
        self.teacher = [EncodedEpisode.build(self._checked(e, f"teacher episode {k}"), self.q)
                        for k, e in enumerate(list(teacher)[:MEMORY_SIZE])]
        self.memory = EpisodeMemory(MEMORY_SIZE)
        if config.prefill_teacher:
            self.memory.extend(self.teacher)
        self.replayed_transitions = 0
        self._states: list[np.ndarray] = []
        self._encs: list[Encoded] = []
        self._actions: list[int] = []
        self._rewards: list[float] = []

    def _checked(self, ep: Episode, what: str) -> Episode:
        if ep.states.shape[1] != self.spec.dim:
            raise ValueError(f"{what} has {ep.states.shape[1]} state variables, expected {self.spec.dim}")
        if ep.actions.size and (ep.actions.min() < 0 or ep.actions.max() >= self.q.n_actions):
            raise ValueError(f"{what} has actions outside 0..{self.q.n_actions - 1}")
        return ep

    # -- acting -------------------------------------------------------------------------------------------------
    def act(self, state: np.ndarray | None = None) -> int:
        """epsilon-greedy action for the current state (the last observed one if `state` is None)."""
        enc = self._encs[-1] if state is None else self.q.encode(state)
        if self.config.epsilon > 0.0 and self.rng.random() < self.config.epsilon:
            return int(self.rng.integers(self.q.n_actions))
        return int(np.argmax(self.q.q_from_encoded(enc)))

    # -- one episode ----------------------------------------------------------------------------------------------
    def begin_episode(self, state: np.ndarray) -> None:
        s = np.asarray(state, dtype=np.float64).reshape(-1)
        self._states, self._encs, self._actions, self._rewards = [s], [self.q.encode(s)], [], []

    def observe(self, action: int, reward: float, next_state: np.ndarray, terminal: bool) -> None:
        """Online Q-learning update for the transition just executed."""
        s1 = np.asarray(next_state, dtype=np.float64).reshape(-1)
        e1 = self.q.encode(s1)
        pair = Encoded.stack([self._encs[-1], e1])
        self.q.update(pair, np.array([action]), np.array([reward], dtype=np.float64), terminal,
                      self.config.gamma, self.config.eta)
        self._states.append(s1)
        self._encs.append(e1)
        self._actions.append(int(action))
        self._rewards.append(float(reward))

    def end_episode(self, terminal: bool, outcome: str | None = None, meta: dict | None = None) -> Episode:
        """Store the finished episode and run the setup's replays. `terminal` is False for a time-out."""
        ep = Episode(np.stack(self._states), np.array(self._actions, dtype=np.int64),
                     np.array(self._rewards, dtype=np.float64), terminal and len(self._actions) > 0,
                     source="own", outcome=outcome, meta=dict(meta or {}))
        self.after_episode(EncodedEpisode(ep, Encoded.stack(self._encs)))
        return ep

    def after_episode(self, item: EncodedEpisode) -> None:
        cfg = self.config
        if cfg.replay_own and len(item.episode) > 0:
            self.memory.add(item)
        if cfg.replay_teacher:
            for t in self.teacher:
                reverse_replay(self.q, t, cfg.gamma, cfg.eta)
                self.replayed_transitions += len(t.episode)
        if cfg.replay_own:
            self.replayed_transitions += self.memory.replay(self.q, cfg.gamma, cfg.eta)

    # -- checkpointing ---------------------------------------------------------------------------------------------
    def state_dict(self) -> tuple[dict[str, np.ndarray], dict]:
        """Arrays and JSON-able metadata that restore this agent exactly (weights, memory, RNG)."""
        arrays: dict[str, np.ndarray] = {"W": self.q.W}
        mem_meta = []
        for k, it in enumerate(self.memory):
            ep = it.episode
            if ep.source == "teacher":
                ti = next(i for i, t in enumerate(self.teacher) if t is it)
                mem_meta.append({"source": "teacher", "teacher_index": ti})
                continue
            arrays[f"mem{k}_states"], arrays[f"mem{k}_actions"] = ep.states, ep.actions
            arrays[f"mem{k}_rewards"] = ep.rewards
            mem_meta.append({"source": "own", "key": f"mem{k}", "terminal": ep.terminal, "outcome": ep.outcome})
        meta = {"rng": self.rng.bit_generator.state, "memory": mem_meta,
                "replayed_transitions": self.replayed_transitions}
        return arrays, _jsonable(meta)

    def load_state_dict(self, arrays: dict[str, np.ndarray], meta: dict) -> None:
        w = np.asarray(arrays["W"], dtype=np.float64)
        if w.shape != self.q.W.shape:
            raise ValueError(f"checkpoint weights have shape {w.shape}, this agent expects {self.q.W.shape}")
        self.q.W[...] = w
        self.rng.bit_generator.state = meta["rng"]
        self.memory = EpisodeMemory(MEMORY_SIZE)
        for m in meta["memory"]:
            if m["source"] == "teacher":
                self.memory.add(self.teacher[int(m["teacher_index"])])
            else:
                k = m["key"]
                ep = Episode(arrays[f"{k}_states"], arrays[f"{k}_actions"], arrays[f"{k}_rewards"], m["terminal"],
                             source="own", outcome=m.get("outcome"))
                self.memory.add(EncodedEpisode.build(ep, self.q))
        self.replayed_transitions = int(meta.get("replayed_transitions", 0))


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    return x
