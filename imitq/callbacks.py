"""The experiment callback protocol: a base class whose hooks do nothing, so a callback overrides only what it needs.

`run_experiment`, `evaluate_policy` and the teacher recording call, in this order: `on_run_start` once, then per
episode `on_episode_start`, `on_step` after every executed action and `on_episode_end`, and `on_run_end` once (also
after an error). The rerun recorder (`imitq.recording.Recorder`) and the pool's parent watch are callbacks; `Hooks`
wraps an object that has some of these methods but cannot subclass `Callback`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

# Which episodes a recording callback draws (`imitq.recording.make_recorder`, `--rerun-episodes`): every one, or those
# of one kind. Here, where the command line reads them without importing rerun.
ALL_EPISODES = "all"
EPISODE_FILTERS = (ALL_EPISODES, "scoring", "training")
DRAW_EVERY = 10  # a recording draws every DRAW_EVERY-th episode of each kind in full


class Callback:
    """Hooks into a run; subclass and override the ones you need."""

    def on_run_start(self, config: dict, run_dir: Any) -> None:
        """The run's configuration (as JSON data) and its folder."""

    def on_episode_start(self, trial: int, kind: str, episode_index: int, env: Any) -> None:
        """Before the reset; `kind` is "training", "scoring", "evaluate" or "teacher"; `env` the raw environment."""

    def on_step(self, env: Any, action: int, reward: float, info: Any) -> None:
        """After each executed action."""

    def on_episode_end(self, trial: int, kind: str, episode_index: int, outcome: str, episode_return: float,
                       n_actions: int, duration_s: float, success_rate: float) -> None:
        """After the episode (and, in a learning run, after its replays); `success_rate` is NaN outside a run."""

    def on_run_end(self) -> None:
        """After the last episode, or after an error."""


def checked(callbacks: Sequence[Any]) -> tuple[Callback, ...]:
    """The callbacks as a tuple, each a `Callback` (else a TypeError naming it)."""
    out = tuple(callbacks)
    for cb in out:
        if not isinstance(cb, Callback):
            raise TypeError(f"callbacks must subclass imitq.callbacks.Callback, got {type(cb).__name__}")
    return out


class Hooks(Callback):
    """A `Callback` made of another object's same-named methods, for hook objects that cannot subclass `Callback`
    (the robot's `tasks.hardware.progress.TrialProgress`: `tasks` never imports imitq)."""

    def __init__(self, obj: Any) -> None:
        self.obj = obj
        for name in ("on_run_start", "on_episode_start", "on_step", "on_episode_end", "on_run_end"):
            hook = getattr(obj, name, None)
            if hook is not None:
                setattr(self, name, hook)
