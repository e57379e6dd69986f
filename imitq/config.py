"""The one declaration of every learner option: `AgentConfig` (with its `FeatureConfig`), the paper's setups, and the
checks of every value.

Each option is a dataclass field made with `imitq.declare.option(...)`: its default, its help text and its allowed
values live in the field's metadata, so the command line (`imitq.flags`) and the validation (`imitq.declare.validate`)
are generated from the same place. This module and its imports (`imitq.declare`, `imitq.features`) never import numba.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

from imitq.declare import option, validate
from imitq.features import FeatureConfig

# The paper's setups (§7.1): what happens after each episode. One table; AgentConfig derives its switches from it.
SETUPS: dict[str, dict[str, bool]] = {
    "i": {"replay_teacher": False, "replay_own": False, "prefill_teacher": False},
    "ii": {"replay_teacher": True, "replay_own": False, "prefill_teacher": False},
    "iii": {"replay_teacher": False, "replay_own": True, "prefill_teacher": False},
    "iv": {"replay_teacher": False, "replay_own": True, "prefill_teacher": True},
}
MEMORY_SIZE = 36  # the paper's episodic memory, and the number of teacher episodes
# The success-rate window (§7): goals among the last 50 scoring episodes; on the real robot, where fewer episodes can
# be run, the paper averages over 20.
SUCCESS_WINDOW = 50
ROBOT_SUCCESS_WINDOW = 20
TRIALS = 200  # the paper's run length (Fig. 2, Fig. 3)
SCORING_POSITIONS = 10  # the scoring test's ball positions, one scoring episode each in turn (§7)
# The longest success window a run takes: 50 times the paper's 200 trials. Its history starts as `window` failures,
# so a window longer than the run only caps the curve at trial/window, and one of billions fails for memory.
MAX_SUCCESS_WINDOW = 10_000


@dataclass(frozen=True)
class AgentConfig:
    """The learner: the paper's setup and its parameters (§7.1: eta 0.2, gamma 0.98, epsilon 0)."""

    setup: str = option("i", "the paper's setup: i online only, ii + teacher replay, iii + own-episode replay, "
                        "iv + own-episode replay with the memory starting as the teacher episodes",
                        choices=tuple(SETUPS))
    gamma: float = option(0.98, "discount factor", low=0.0, high=1.0, low_open=True)
    # At most 1: a step of 1 moves Q(s, a) onto its target; a larger one overshoots it, and at 2 or more each update
    # leaves Q(s, a) at least as far from its target as it was, so the weights grow without bound.
    eta: float = option(0.2, "step size of eq. 4: one update moves Q(s, a) by eta * delta (1: onto the target)",
                        low=0.0, high=1.0, low_open=True)
    epsilon: float = option(0.0, "epsilon-greedy exploration", low=0.0, high=1.0)
    symmetry: bool = option(True, "the mirror symmetry: one turn head for both turns, forward/backward learned on "
                            "one half of the state space")
    shared_state_features: bool = option(True, "the 140 state-only generic features shared by all actions "
                                         "(off: an ablation, action features only)")
    features: FeatureConfig = field(default_factory=FeatureConfig)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def replay_teacher(self) -> bool:
        return SETUPS[self.setup]["replay_teacher"]

    @property
    def replay_own(self) -> bool:
        return SETUPS[self.setup]["replay_own"]

    @property
    def prefill_teacher(self) -> bool:
        return SETUPS[self.setup]["prefill_teacher"]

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


def setup_config(name: str, **overrides: Any) -> AgentConfig:
    """The paper's setup `name` (i, ii, iii, iv) with optional overrides (gamma=..., eta=..., features=...)."""
    if name not in SETUPS:
        raise ValueError(f"setup must be one of {', '.join(SETUPS)}, got {name!r}")
    return replace(AgentConfig(setup=name), **{k: v for k, v in overrides.items() if v is not None})


def with_overrides(config: AgentConfig, overrides: dict[str, Any]) -> AgentConfig:
    """`config` with dotted-path overrides ({"gamma": 0.99, "features.unique_subsets": True}); validated."""
    top = {k: v for k, v in overrides.items() if "." not in k}
    nested: dict[str, dict[str, Any]] = {}
    for k, v in overrides.items():
        if "." in k:
            head, rest = k.split(".", 1)
            nested.setdefault(head, {})[rest] = v
    for head, sub in nested.items():
        top[head] = replace(getattr(config, head), **sub)
    return replace(config, **top)
