"""imitq: linear Q-learning over generic features, with imitation and episodic memory (the learner).

The core knows numpy and the dm_env / gymnasium interfaces only; it never imports mujoco, dm_control or `tasks`
(only `imitq.cli_world`, which the command line imports lazily inside the subcommands that need the world).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from imitq.policy import GreedyPolicy

__all__ = ["load_policy"]


def load_policy(path: Any) -> GreedyPolicy:
    """Load a policy file (policy.json / policy.npz / run folder); `.act(state) -> int` is greedy."""
    from imitq.policy import load_policy as _load

    return _load(path)
