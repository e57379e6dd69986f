"""Recording teacher episodes (paper §5): the successful episodes of a teacher policy, failures discarded."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from imitq.callbacks import Callback, checked
from imitq.replay import Episode
from imitq.words import count


class TeachingError(RuntimeError):
    """The teacher did not succeed often enough."""


@dataclass
class Teaching:
    """A recording in progress: the successful episodes so far and the attempts they took. `record_teacher_episodes`
    adds to one in place, so a caller keeps the episodes of a recording that was interrupted (hours of teaching on a
    robot) and can go on from them: the next attempt draws the situation an uninterrupted recording would have."""

    episodes: list[Episode] = field(default_factory=list)
    attempts: int = 0


def record_teacher_episodes(teacher: Any, train_env: Any, n: int, seed: int, max_attempts: int | None = None,
                            progress: bool = True, callbacks: Sequence[Callback] = (),
                            so_far: Teaching | None = None) -> list[Episode]:
    """Successful episodes of `teacher` (a callable state -> action, with an optional `reset()`) on training situations
    with reset seeds derive_seed(seed, k, TEACHER) for attempts k = 0, 1, ... until `n` successes (failures are
    discarded). `so_far`: a recording to go on from (and to add to as episodes succeed); the episodes in it count
    towards `n`.

    Never the scoring test's positions: demonstrating those first (10 of the 36) started setup iv no faster
    (docs/experiments.md)."""
    from imitq.envs import adapt
    from imitq.experiment import TEACHER, derive_seed, run_episode

    callbacks = checked(callbacks)
    env = adapt(train_env)
    so_far = Teaching() if so_far is None else so_far
    # 5 attempts a success still wanted, and 20: a resumed recording (so_far) gets its own allowance, so one that
    # stopped for too few successes can go on.
    max_attempts = max_attempts or so_far.attempts + 5 * max(n - len(so_far.episodes), 0) + 20
    episodes = so_far.episodes
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n, initial=min(len(episodes), n), desc="teacher episodes", unit="ep", leave=False)
    while len(episodes) < n:
        attempts = so_far.attempts
        if attempts >= max_attempts:
            raise TeachingError(f"the teacher succeeded in only {len(episodes)} of {count(attempts, 'episode')}; wanted {n}")
        rseed = derive_seed(seed, attempts, TEACHER)
        meta = {"kind": "training", "seed": rseed}
        if hasattr(teacher, "reset"):
            teacher.reset()
        for cb in callbacks:
            cb.on_episode_start(0, meta["kind"], attempts, env.env)
        res = run_episode(env, teacher, seed=rseed, callbacks=callbacks, raw_env=env.env)
        for cb in callbacks:
            cb.on_episode_end(0, meta["kind"], attempts, res.outcome, res.ret, res.n_actions, res.duration_s, math.nan)
        so_far.attempts += 1
        if res.outcome == "success":
            ep = res.episode
            ep.source, ep.meta = "teacher", {**meta, "duration_s": res.duration_s}
            episodes.append(ep)
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return episodes
