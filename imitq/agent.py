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

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from imitq.features import FeatureConfig, FeatureSet, StateSpec
from imitq.novelty import BONUS_MODES, VisitCounts
from imitq.q import ActionMap, Encoded, LinearQ
from imitq.replay import MARGIN_FORMS, EncodedEpisode, Episode, EpisodeMemory, margin_step, reverse_replay

MARGIN_EPISODES = ("replayed", "all", "successes")
# which replays use the n-step target (the others use the paper's 1-step one): "all"; "teacher" = teacher episodes only
# (demonstrations come from one good policy, so their uncorrected n-step returns are the least biased); "teacher_phase"
# = every replay while teacher episodes are still replayed (in iv: until the last leaves the memory, near trial 18)
N_STEP_SCOPES = ("all", "teacher", "teacher_phase")
MAX_REPEAT = 100  # longest exploratory run of epsilon_repeat, in actions: more than a 300 s episode holds


@dataclass(frozen=True)
class AgentConfig:
    setup: str = "i"
    gamma: float = 0.98
    eta: float = 0.2
    epsilon: float = 0.0
    replay_teacher: bool = False
    replay_own: bool = False
    prefill_teacher: bool = False
    memory_size: int = 36
    symmetry: bool = True
    shared_state_features: bool = True
    step_norm: str = "generic"
    teacher_margin: float = 0.0  # > 0: a large-margin step on the teacher episodes after each replay (not the paper's)
    # which teacher episodes the margin step uses: "replayed" = those the setup replays (in iv: the ones still in the
    # memory, so it fades out by trial 18), "all" = all of them for the whole run (as DQfD keeps its demonstrations),
    # "successes" = the replayed teacher episodes and the agent's own successful episodes in its memory (self-imitation)
    margin_episodes: str = "replayed"
    margin_form: str = "value"  # "value" or "gap" (DQfD's loss, heads only): see imitq.replay.margin_step
    timeout_terminal: bool = False  # True: store a time-out as terminal (no bootstrap in replay; not the default)
    pretrain_passes: int = 0  # > 0: run the after-episode replays this often before the first episode (DQfD-style)
    n_step: int = 1  # > 1: replays bootstrap n transitions ahead (DQfD's n-step return); online updates stay 1-step
    n_step_weight: float = 1.0  # with n_step > 1: the n-step target's share, the 1-step target's is the rest
    n_step_scope: str = "all"  # with n_step > 1: which replays use it, one of N_STEP_SCOPES
    n_step_cut: bool = False  # with n_step > 1: stop each n-step sum at the first non-greedy stored action
    # Q(s, a) of every state and action before learning: the paper's 0; > 0 is optimistic, so with epsilon 0 the greedy
    # agent tries what it has not yet tried (Sutton & Barto, section 2.6)
    q_init: float = 0.0
    # > 1: epsilon-z-greedy (Dabney et al. 2021): an exploratory action is repeated n ~ zeta(mu) times (n <= 100), so
    # exploration makes runs, not single steps that the greedy policy undoes; 0: plain epsilon-greedy, the paper's
    epsilon_repeat: float = 0.0
    # > 0: epsilon falls linearly from `epsilon` at trial 0 to 0 at this trial (then greedy); 0: constant, the paper's
    epsilon_decay_trials: int = 0
    # > 0: a count-based exploration bonus beta / sqrt(N(s, a) + 1) on the generic features' visit pseudo-counts
    # (imitq.novelty); count_bonus_mode "act" adds it to Q when choosing an action, "reward" to every learned reward
    count_bonus: float = 0.0
    count_bonus_mode: str = "act"
    features: FeatureConfig = field(default_factory=FeatureConfig)

    def __post_init__(self) -> None:
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma}")
        if not self.eta > 0.0:
            raise ValueError(f"eta must be > 0, got {self.eta}")
        if not self.teacher_margin >= 0.0:
            raise ValueError(f"teacher_margin must be >= 0, got {self.teacher_margin}")
        if self.margin_episodes not in MARGIN_EPISODES:
            raise ValueError(f"margin_episodes must be one of {MARGIN_EPISODES}, got {self.margin_episodes!r}")
        if self.margin_form not in MARGIN_FORMS:
            raise ValueError(f"margin_form must be one of {MARGIN_FORMS}, got {self.margin_form!r}")
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {self.epsilon}")
        if self.pretrain_passes < 0:
            raise ValueError(f"pretrain_passes must be >= 0, got {self.pretrain_passes}")
        if self.n_step < 1:
            raise ValueError(f"n_step must be >= 1, got {self.n_step}")
        if not 0.0 <= self.n_step_weight <= 1.0:
            raise ValueError(f"n_step_weight must be in [0, 1], got {self.n_step_weight}")
        if self.n_step_scope not in N_STEP_SCOPES:
            raise ValueError(f"n_step_scope must be one of {N_STEP_SCOPES}, got {self.n_step_scope!r}")
        if self.memory_size < 1:
            raise ValueError(f"memory_size must be >= 1, got {self.memory_size}")
        if not (self.epsilon_repeat == 0.0 or 1.0 < self.epsilon_repeat < math.inf):
            raise ValueError(f"epsilon_repeat must be 0 (off) or a zeta exponent > 1, got {self.epsilon_repeat}")
        if self.epsilon_decay_trials < 0:
            raise ValueError(f"epsilon_decay_trials must be >= 0, got {self.epsilon_decay_trials}")
        if not (math.isfinite(self.count_bonus) and self.count_bonus >= 0.0):
            raise ValueError(f"count_bonus must be a finite number >= 0, got {self.count_bonus}")
        if self.count_bonus_mode not in BONUS_MODES:
            raise ValueError(f"count_bonus_mode must be one of {BONUS_MODES}, got {self.count_bonus_mode!r}")
        if not math.isfinite(self.q_init):
            raise ValueError(f"q_init must be a finite number, got {self.q_init}")

    @property
    def needs_teacher(self) -> bool:
        return self.replay_teacher or self.prefill_teacher

    def to_json(self) -> dict:
        d = asdict(self)
        d["features"] = self.features.to_json()
        return d

    @classmethod
    def from_json(cls, d: dict) -> AgentConfig:
        d = dict(d)
        d["features"] = FeatureConfig.from_json(d["features"])
        return cls(**d)


SETUPS: dict[str, AgentConfig] = {
    "i": AgentConfig(setup="i"),
    "ii": AgentConfig(setup="ii", replay_teacher=True),
    "iii": AgentConfig(setup="iii", replay_own=True),
    "iv": AgentConfig(setup="iv", replay_own=True, prefill_teacher=True),
}


def setup_config(name: str, **overrides) -> AgentConfig:
    """The paper's setup `name` (i, ii, iii, iv) with optional overrides (gamma=..., eta=..., ...)."""
    if name not in SETUPS:
        raise ValueError(f"unknown setup {name!r}; expected one of {sorted(SETUPS)}")
    return replace(SETUPS[name], **{k: v for k, v in overrides.items() if v is not None})


def build_q(spec: StateSpec, config: AgentConfig, n_actions: int = 4) -> LinearQ:
    """The Q-function of `config` for `spec`; the symmetry needs the robot's four actions and a mirrored spec."""
    features = FeatureSet.from_spec(spec, config.features)
    if config.symmetry:
        if n_actions != 4:
            raise ValueError(f"the mirror symmetry is defined for the 4 soccer actions, env has {n_actions}")
        amap = ActionMap.soccer(symmetry=True)
    else:
        amap = ActionMap.soccer(symmetry=False) if n_actions == 4 else ActionMap.plain(n_actions)
    return LinearQ(spec, features, amap, shared=config.shared_state_features, step_norm=config.step_norm)


class Agent:
    """epsilon-greedy linear Q-learner with teacher replay and episodic memory."""

    def __init__(self, spec: StateSpec, config: AgentConfig, teacher: Sequence[Episode] = (), seed: int = 0,
                 n_actions: int = 4, q: LinearQ | None = None):
        self.spec, self.config = spec, config
        if q is None:
            q = build_q(spec, config, n_actions)
            q.fill(config.q_init)
        self.q = q
        self.visits = VisitCounts(q) if config.count_bonus > 0.0 else None
        self.rng = np.random.default_rng(seed)
        if config.needs_teacher and not teacher:
            raise ValueError(f"setup {config.setup} needs teacher episodes, none given")
        self.teacher = [EncodedEpisode.build(self._checked(e, "teacher"), self.q) for e in teacher]
        self.memory = EpisodeMemory(config.memory_size)
        if config.prefill_teacher:
            self.memory.extend(self.teacher[-config.memory_size:])
        self.replayed_transitions = 0
        for _ in range(config.pretrain_passes):  # the setup's own replays, before any episode: teacher data only
            self.after_episode(None)
        self._states: list[np.ndarray] = []
        self._encs: list[Encoded] = []
        self._actions: list[int] = []
        self._rewards: list[float] = []
        self._repeat_action, self._repeat_left = 0, 0
        self.epsilon = config.epsilon  # this trial's, see begin_trial

    def begin_trial(self, trial: int) -> None:
        """Set this trial's epsilon from the schedule (`epsilon_decay_trials`; constant by default)."""
        n = self.config.epsilon_decay_trials
        self.epsilon = self.config.epsilon * max(0.0, 1.0 - trial / n) if n > 0 else self.config.epsilon

    def _checked(self, ep: Episode, what: str) -> Episode:
        if ep.states.shape[1] != self.spec.dim:
            raise ValueError(f"{what} episode has {ep.states.shape[1]} state variables, expected {self.spec.dim}")
        if ep.actions.size and (ep.actions.min() < 0 or ep.actions.max() >= self.q.n_actions):
            raise ValueError(f"{what} episode has actions outside 0..{self.q.n_actions - 1}")
        return ep

    # -- acting -------------------------------------------------------------------------------------------------
    def act(self, state: np.ndarray | None = None, greedy: bool = False) -> int:
        """epsilon-greedy action for the current state (the last observed one if `state` is None).

        With `epsilon_repeat` an exploratory action starts a run of that action, which the following calls finish
        (in this episode) before they look at Q again; `greedy=True` ignores and keeps the run.
        """
        if state is None:
            enc = self._encs[-1]
        else:
            enc = self.q.encode(state)
        if not greedy and self._repeat_left > 0:
            self._repeat_left -= 1
            return self._repeat_action
        if not greedy and self.epsilon > 0.0 and self.rng.random() < self.epsilon:
            action = int(self.rng.integers(self.q.n_actions))
            if self.config.epsilon_repeat > 0.0:
                n = min(int(self.rng.zipf(self.config.epsilon_repeat)), MAX_REPEAT)
                self._repeat_action, self._repeat_left = action, n - 1
            return action
        values = self.q.q_from_encoded(enc)
        if not greedy and self.visits is not None and self.config.count_bonus_mode == "act":
            values = values + self.visits.action_bonus(self.config.count_bonus, enc)
        return int(np.argmax(values))

    # -- one episode ----------------------------------------------------------------------------------------------
    def begin_episode(self, state: np.ndarray) -> None:
        s = np.asarray(state, dtype=np.float64).reshape(-1)
        self._states, self._encs, self._actions, self._rewards = [s], [self.q.encode(s)], [], []
        self._repeat_action, self._repeat_left = 0, 0  # an exploratory run ends with its episode

    def observe(self, action: int, reward: float, next_state: np.ndarray, terminal: bool) -> None:
        """Online Q-learning update for the transition just executed."""
        s1 = np.asarray(next_state, dtype=np.float64).reshape(-1)
        e1 = self.q.encode(s1)
        pair = Encoded.stack([self._encs[-1], e1])
        learned = reward
        if self.visits is not None:
            self.visits.add(self._encs[-1], 0, action)
            if self.config.count_bonus_mode == "reward":
                learned += float(self.visits.bonus(self.config.count_bonus, self._encs[-1], 0, action)[0])
        self.q.update(pair, np.array([action]), np.array([learned], dtype=np.float64), terminal,
                      self.config.gamma, self.config.eta)
        self._states.append(s1)
        self._encs.append(e1)
        self._actions.append(int(action))
        self._rewards.append(float(reward))

    def end_episode(self, terminal: bool, outcome: str | None = None, meta: dict | None = None) -> Episode:
        """Store the finished episode and run the setup's replays. `terminal` is False for a time-out."""
        if self.config.timeout_terminal and outcome == "timeout":
            terminal = True
        ep = Episode(np.stack(self._states), np.array(self._actions, dtype=np.int64),
                     np.array(self._rewards, dtype=np.float64), terminal and len(self._actions) > 0,
                     source="own", outcome=outcome, meta=dict(meta or {}))
        item = EncodedEpisode(ep, Encoded.stack(self._encs))
        self.after_episode(item)
        return ep

    def after_episode(self, item: EncodedEpisode | None) -> None:
        cfg = self.config
        if cfg.replay_own and item is not None and len(item.episode) > 0:
            self.memory.add(item)
        n_teacher, n_own = self._n_steps()
        rewards_of = self._bonused_rewards if self.visits is not None and cfg.count_bonus_mode == "reward" else None
        if cfg.replay_teacher:
            for t in self.teacher:
                reverse_replay(self.q, t, cfg.gamma, cfg.eta, n_teacher, cfg.n_step_weight, cfg.n_step_cut,
                               rewards=None if rewards_of is None else rewards_of(t))
                self.replayed_transitions += len(t.episode)
        if cfg.replay_own:
            self.replayed_transitions += self.memory.replay(self.q, cfg.gamma, cfg.eta, n_own, cfg.n_step_weight,
                                                            n_step_teacher=n_teacher, n_step_cut=cfg.n_step_cut,
                                                            rewards_of=rewards_of)
        if cfg.teacher_margin > 0.0:
            if cfg.replay_teacher or cfg.margin_episodes == "all":
                shown = self.teacher
            elif cfg.margin_episodes == "successes":
                shown = [it for it in self.memory if it.episode.source == "teacher" or it.episode.outcome == "success"]
            else:
                shown = [it for it in self.memory if it.episode.source == "teacher"]
            for t in shown:
                margin_step(self.q, t, cfg.teacher_margin, cfg.eta, cfg.margin_form)

    def _bonused_rewards(self, item: EncodedEpisode) -> np.ndarray:
        """The episode's rewards plus the bonus of each stored (s, a) under the current counts."""
        ep = item.episode
        return ep.rewards + self.visits.bonus(self.config.count_bonus, item.enc, np.arange(len(ep)), ep.actions)

    def _n_steps(self) -> tuple[int, int]:
        """The replay horizons of teacher and own episodes in this after-episode pass (see N_STEP_SCOPES)."""
        cfg = self.config
        if cfg.n_step_scope == "all":
            return cfg.n_step, cfg.n_step
        if cfg.n_step_scope == "teacher":
            return cfg.n_step, 1
        teacher_phase = cfg.replay_teacher or self.memory.count("teacher") > 0
        return (cfg.n_step, cfg.n_step) if teacher_phase else (1, 1)

    # -- checkpointing ---------------------------------------------------------------------------------------------
    def state_dict(self) -> tuple[dict[str, np.ndarray], dict]:
        """Arrays and JSON-able metadata that restore this agent exactly (weights, memory, RNG)."""
        arrays: dict[str, np.ndarray] = {"W": self.q.W}
        if self.visits is not None:
            arrays["visit_counts"] = self.visits.C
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
        if self.visits is not None:
            if "visit_counts" not in arrays:
                raise ValueError("checkpoint has no visit counts, but this agent's config has a count bonus")
            self.visits.C[...] = np.asarray(arrays["visit_counts"], dtype=np.float64)
        self.rng.bit_generator.state = meta["rng"]
        self.memory = EpisodeMemory(self.config.memory_size)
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
