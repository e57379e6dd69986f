"""Several soccer worlds stepped together: one `mujoco.rollout` call over all of them, on several threads.

`SoccerVectorEnv` is a gymnasium `VectorEnv` (next-step autoreset, like gymnasium's own). Each world is a full
`SoccerEnv` (its own model, task and RNG); only the macro action's physics is batched, so rewards, outcomes and
observations come from the same task code as a single env. Results do not depend on the thread count; they match a
single env to about 1e-12 (the solver's warm start is not carried between actions in a batch).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import mujoco.rollout
import numpy as np
from dm_control.rl.control import PhysicsError
from gymnasium.vector.utils import batch_space

from robosapien_io.args import SEED_MAX
from tasks.actions import check_actions
from tasks.gym_env import SoccerEnv
from tasks.physics import sensors_skipped
from tasks.soccer import check_seed


class SoccerVectorEnv(gym.vector.VectorEnv):
    """`num_envs` soccer worlds whose macro actions run in one multi-threaded rollout."""

    # rgb_array only: render() gives one frame per world; "human" shows one world (gymnasium.make).
    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"],
                "render_fps": SoccerEnv.metadata["render_fps"]}

    def __init__(self, task: str = "training", num_envs: int = 2, *, nthread: int = 2, max_episode_steps: int | None = None,
                 **env_kwargs: Any) -> None:
        counts = {"num_envs": num_envs, "nthread": nthread}
        if max_episode_steps is not None:
            counts["max_episode_steps"] = max_episode_steps
        for name, value in counts.items():
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        num_envs, nthread = int(num_envs), int(nthread)
        # gymnasium's make_vec passes a spec's max_episode_steps to a vector entry point, which then truncates each
        # world's episode after that many steps, as the TimeLimit wrapper does a single env's.
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        if env_kwargs.get("render_mode") == "human":
            raise ValueError("SoccerVectorEnv: render_mode='human' shows one world; use gymnasium.make for it, or "
                             "render_mode='rgb_array' here (render() returns one frame per world)")
        self.envs = [SoccerEnv(task, **env_kwargs) for _ in range(num_envs)]
        self.render_mode = self.envs[0].render_mode
        self.num_envs = num_envs
        self.single_action_space = self.envs[0].action_space
        self.single_observation_space = self.envs[0].observation_space
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        model = self.envs[0].physics.model.ptr
        self._datas = [mujoco.MjData(model) for _ in range(min(nthread, num_envs))]
        self._pool = mujoco.rollout.Rollout(nthread=len(self._datas))
        self._needs_reset = np.zeros(num_envs, dtype=bool)
        self._steps = np.zeros(num_envs, dtype=np.int64)  # steps since each world's reset
        self._obs = np.zeros((num_envs,) + self.single_observation_space.shape,
                             dtype=self.single_observation_space.dtype)  # a masked reset returns the others'
        self._started = False

    def _check_open(self) -> None:
        if self.closed:  # gymnasium's flag, set by close(): the rollout pool is gone, and MuJoCo's error named no env
            raise gym.error.ClosedEnvironmentError("SoccerVectorEnv: the env is closed; make a new one")

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every world, or with `options={"reset_mask": mask}` (a bool array, one per world, as gymnasium's own
        vector envs take it) only the chosen ones; the others keep their episodes and return their last observation."""
        self._check_open()
        options = dict(options or {})
        mask = self._reset_mask(options.pop("reset_mask", None))
        # Every seed is checked before any world resets: a refused reset leaves all of them as they were.
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, list | tuple | np.ndarray):
            if len(seed) != self.num_envs:
                raise ValueError(f"reset: expected {self.num_envs} seeds, got {len(seed)}")
            seeds = [None if s is None else check_seed(s, name=f"seed[{i}]") for i, s in enumerate(seed)]
        else:  # world i takes seed + i, so the last one must fit too
            high = SEED_MAX - (self.num_envs - 1)
            why = f" for {self.num_envs} worlds (they take seed, seed + 1, ..., seed + {self.num_envs - 1})" \
                if self.num_envs > 1 else ""
            first = check_seed(seed, high=high, why=why)
            seeds = [first + i for i in range(self.num_envs)]
        infos: dict[str, Any] = {}
        for i, (env, s) in enumerate(zip(self.envs, seeds, strict=True)):
            if mask[i]:
                self._obs[i], info = env.reset(seed=s, options=options or None)
                infos = self._add_info(infos, info, i)
        self._needs_reset[mask] = False
        self._steps[mask] = 0
        self._started = True
        return self._obs.copy(), infos

    def _reset_mask(self, mask: Any) -> np.ndarray:
        """Which worlds a reset resets: all, or those of `reset_mask`; every world on the first reset."""
        if mask is None:
            return np.ones(self.num_envs, dtype=bool)
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
            raise ValueError(f"reset: options['reset_mask'] must be a numpy bool array of shape ({self.num_envs},), "
                             f"got {mask!r}")
        if not mask.any():
            raise ValueError("reset: options['reset_mask'] resets no world; give at least one True")
        if not self._started and not mask.all():
            raise gym.error.ResetNeeded("reset: the first reset resets every world (leave out reset_mask)")
        return mask.copy()

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Each world's method `name` called with the arguments (an attribute that is not callable: its value), as
        gymnasium's SyncVectorEnv does."""
        self._check_open()
        out = []
        for env in self.envs:
            value = env.get_wrapper_attr(name)
            out.append(value(*args, **kwargs) if callable(value) else value)
        return tuple(out)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Each world's attribute `name` (e.g. "task", "physics")."""
        return self.call(name)

    def set_attr(self, name: str, values: Any) -> None:
        """Set each world's attribute `name`: one value for all, or a list or tuple of one per world."""
        self._check_open()
        if not isinstance(values, list | tuple):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"set_attr: expected {self.num_envs} values (one per world), got {len(values)}")
        for env, value in zip(self.envs, values, strict=True):
            env.set_wrapper_attr(name, value)

    def step(self, actions):
        self._check_open()
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        actions = check_actions(actions, self.num_envs)  # all of them, before any world moves
        obs = np.empty((self.num_envs,) + self.single_observation_space.shape)
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        stepping = [i for i in range(self.num_envs) if not self._needs_reset[i]]
        self._rollout(stepping, actions)
        for i, env in enumerate(self.envs):
            if self._needs_reset[i]:
                obs[i], info = env.reset()
                self._steps[i] = 0
            else:
                obs[i], rewards[i], terminated[i], truncated[i], info = env.step(actions[i])
                self._steps[i] += 1
            infos = self._add_info(infos, info, i)
        if self.max_episode_steps is not None:
            truncated |= ~self._needs_reset & (self._steps >= self.max_episode_steps)
        self._needs_reset = terminated | truncated
        self._obs[:] = obs
        return obs, rewards, terminated, truncated, infos

    def _rollout(self, worlds: list[int], actions: np.ndarray) -> None:
        """Run the chosen worlds' macro actions in one rollout and hand each task its states."""
        if not worlds:
            return
        tasks_ = [self.envs[i].task for i in worlds]
        physics = [self.envs[i].physics for i in worlds]
        ctrls = np.stack([t.plan(int(actions[i]), p) for t, p, i in zip(tasks_, physics, worlds, strict=True)])
        starts = np.stack([t.runner.begin(p).copy() for t, p in zip(tasks_, physics, strict=True)])
        warm = np.stack([p.data.qacc_warmstart for p in physics])
        models = [p.model.ptr for p in physics]
        with sensors_skipped(models):
            states, _ = self._pool.rollout(models, self._datas, starts, ctrls[:, :-1], initial_warmstart=warm)
        # Every world checked before any adopts its states: a step that raises leaves all of them where they were,
        # and says which diverged.
        for i, task, st in zip(worlds, tasks_, states, strict=True):
            try:
                task.runner.check(st)  # each runner kept its world's start state from begin()
            except PhysicsError as exc:
                raise PhysicsError(f"world {i}: {exc}") from exc
        for task, ctrl, st in zip(tasks_, ctrls, states, strict=True):
            task.adopt(ctrl, st)

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One frame per world with render_mode="rgb_array", else None."""
        if self.render_mode != "rgb_array":
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        self._pool.close()
        for env in self.envs:
            env.close()
