"""Environment adapters: gymnasium ids or objects, and dm_env environments, behind one small episodic interface.

The learner only needs `reset(seed, options) -> state` and `step(action) -> (state, reward, terminated, truncated,
outcome, sim_time)`. This module imports gymnasium lazily and never imports the simulator: a gymnasium id such as
"tasks:RoboSapien/Training-v0" makes *gymnasium* import the `tasks` module when the env is made, at run time.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any

import numpy as np

MACRO_ACTION_S = 3.6  # one macro action (3.2 s gait + 0.4 s pause); duration fallback when an env reports no time


@dataclass
class StepResult:
    state: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    outcome: str | None
    sim_time: float | None
    info: dict

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated


def _state_of(obs: Any) -> np.ndarray:
    if isinstance(obs, dict):
        if "state" not in obs:
            raise ValueError(f"observation dict has no 'state' entry (keys: {sorted(obs)})")
        obs = obs["state"]
    s = np.asarray(obs, dtype=np.float64).reshape(-1)
    return s


class GymAdapter:
    """A gymnasium env (made from an id, or given)."""

    # A gymnasium reset takes the seed and the options itself (an env that cannot honour them raises).
    seeds_reach_env = positions_reach_env = True

    def __init__(self, env: Any):
        self.env = env
        space = getattr(env, "action_space", None)
        self.n_actions = int(getattr(space, "n", 4))

    def reset(self, seed: int | None = None, options: dict | None = None) -> np.ndarray:
        kwargs: dict[str, Any] = {}
        if seed is not None:
            kwargs["seed"] = int(seed)
        if options:
            kwargs["options"] = options
        obs, self._info = self.env.reset(**kwargs)
        return _state_of(obs)

    def step(self, action: int) -> StepResult:
        obs, reward, terminated, truncated, info = self.env.step(int(action))
        info = dict(info or {})
        outcome = info.get("outcome")
        if truncated and not terminated and outcome is None:
            outcome = "timeout"
        sim_time = info.get("sim_time")
        return StepResult(_state_of(obs), float(reward), bool(terminated), bool(truncated), outcome,
                          None if sim_time is None else float(sim_time), info)

    def close(self) -> None:
        close = getattr(self.env, "close", None)
        if close is not None:
            close()


class DmEnvAdapter:
    """A dm_env.Environment: a dm_control soccer env (`tasks.load(...)`) or the real robot; observation
    {"state": (27,)}, outcome in env.outcome or the timestep.

    dm_env's `reset()` takes no seed, so seeds and positions reach the environment by duck typing:

    - seed: an env whose `task` owns its RNG the dm_control way (`task._random`, a `numpy.random.RandomState`, as
      `dm_control.suite.base.Task` keeps it) is re-seeded by the task's `reseed(seed)` (the soccer tasks': their
      RNG and the scoring cycle, what the gymnasium env's seeded reset does, so the same seed gives the same
      situation through either), or else gets that RNG replaced by `RandomState(seed)`.
    - position: the task's `select_position(k)`, else the env's `reset(position=k)` (the robot's).

    What cannot reach the env is not pretended: `seeds_reach_env` / `positions_reach_env` say whether a seed / a
    position is applied, and `run_experiment` logs situation -1 for an episode whose situation was not set from them
    (the robot's training situations, set up by hand). The reset itself still runs, so a robot run goes on.
    """

    def __init__(self, env: Any):
        self.env = env
        spec = env.action_spec()
        n = getattr(spec, "num_values", None)
        if n is None:
            maximum = getattr(spec, "maximum", None)
            n = int(np.asarray(maximum).item()) + 1 if maximum is not None else 4
        self.n_actions = int(n)
        task = getattr(env, "task", None)
        self._task = task if isinstance(getattr(task, "_random", None), np.random.RandomState) else None
        self._reseed = getattr(self._task, "reseed", None)
        self._select = getattr(self._task, "select_position", None)
        self._reset_takes_position = "position" in inspect.signature(env.reset).parameters
        self.seeds_reach_env = self._task is not None
        self.positions_reach_env = callable(self._select) or self._reset_takes_position

    def reset(self, seed: int | None = None, options: dict | None = None) -> np.ndarray:
        position = (options or {}).get("position")
        if seed is not None and callable(self._reseed):
            self._reseed(int(seed))  # the soccer tasks' own: exactly what tasks.gym_env's seeded reset does
        elif seed is not None and self._task is not None:
            # Another dm_control task draws every situation from its own RNG: re-seeding it repeats them.
            self._task._random = np.random.RandomState(int(seed))
        if position is not None and callable(self._select):
            self._select(int(position))  # the scoring position k, so a resumed run plays the one it logs
            ts = self.env.reset()
        elif position is not None and self._reset_takes_position:
            ts = self.env.reset(position=int(position))
        else:
            ts = self.env.reset()
        return _state_of(ts.observation)

    def _outcome(self, ts: Any) -> str | None:
        for src in (getattr(ts, "info", None), ts.observation if isinstance(ts.observation, dict) else None):
            if isinstance(src, dict) and src.get("outcome") is not None:
                return str(src["outcome"])
        for obj in (self.env, getattr(self.env, "task", None)):
            out = getattr(obj, "outcome", None) if obj is not None else None
            if out is not None and not callable(out):
                return str(out)
        return None

    def step(self, action: int) -> StepResult:
        ts = self.env.step(int(action))
        last = bool(ts.last())
        outcome = self._outcome(ts) if last else None
        discount = 1.0 if ts.discount is None else float(ts.discount)
        terminated = last and (discount == 0.0 or outcome in ("success", "failure", "fall"))
        truncated = last and not terminated
        if truncated and outcome is None:
            outcome = "timeout"
        sim_time = None
        for src in (getattr(ts, "info", None), ts.observation if isinstance(ts.observation, dict) else None):
            if isinstance(src, dict) and "sim_time" in src:
                sim_time = float(np.asarray(src["sim_time"]).item())
        if sim_time is None and hasattr(self.env, "sim_time"):
            sim_time = float(self.env.sim_time)
        return StepResult(_state_of(ts.observation), float(ts.reward or 0.0), terminated, truncated, outcome,
                          sim_time, {})

    def close(self) -> None:
        close = getattr(self.env, "close", None)
        if close is not None:
            close()


def is_dm_env(env: Any) -> bool:
    import dm_env  # lazily: a gymnasium-only caller never loads it

    return isinstance(env, dm_env.Environment) or (hasattr(env, "action_spec") and hasattr(env, "observation_spec")
                                                   and not hasattr(env, "action_space"))


def adapt(env: Any, **make_kwargs: Any) -> GymAdapter | DmEnvAdapter:
    """Wrap a gymnasium id, a gymnasium env or a dm_env environment."""
    if isinstance(env, (GymAdapter, DmEnvAdapter)):
        return env
    if isinstance(env, str):
        import gymnasium

        try:
            made = gymnasium.make(env, disable_env_checker=True, **make_kwargs)
        except gymnasium.error.Error as exc:
            raise ValueError(f"cannot make gymnasium env {env!r}: {exc}") from exc
        return GymAdapter(made)
    if is_dm_env(env):
        return DmEnvAdapter(env)
    if hasattr(env, "reset") and hasattr(env, "step"):
        return GymAdapter(env)
    raise TypeError(f"not an environment: {env!r} (expected a gymnasium id, a gymnasium env or a dm_env env)")
