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

OUTCOMES = ("success", "failure", "fall", "timeout")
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
    """A dm_env.Environment (the real robot): observation {"state": (27,)}, outcome in env.outcome or the timestep.

    dm_env has no seeded reset; seeds and options are ignored (the robot's situations are set up by hand) unless the
    environment's `reset` accepts them.
    """

    def __init__(self, env: Any):
        self.env = env
        spec = env.action_spec()
        n = getattr(spec, "num_values", None)
        if n is None:
            maximum = getattr(spec, "maximum", None)
            n = int(np.asarray(maximum).item()) + 1 if maximum is not None else 4
        self.n_actions = int(n)

    def reset(self, seed: int | None = None, options: dict | None = None) -> np.ndarray:
        position = (options or {}).get("position")
        if position is not None and "position" in inspect.signature(self.env.reset).parameters:
            ts = self.env.reset(position=int(position))  # the scoring position k, so a resumed run keeps its order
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
    try:
        import dm_env
    except ImportError:  # pragma: no cover
        return False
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
