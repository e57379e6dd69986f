"""Tiny gymnasium environments standing in for the simulation in the imitq tests, and checks of the toys themselves.

- `ChainEnv`: a 1-D chain; walk_forward moves right, walk_backward left, the turns stay. Goal at the right end.
- `GridSoccerEnv`: a robot on a small grid with 8 headings pushes a ball into a goal with the robot's four actions
  (0 walk_forward, 1 walk_backward, 2 turn_right, 3 turn_left), the paper's rewards and `info["outcome"]`, a 9-variable
  state with a mirror symmetry (y -> -y), training situations by seed and 10 fixed scoring positions.
- `PlannerTeacher`: an optimal teacher for the grid (breadth-first search over its deterministic dynamics).
"""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

from imitq.features import StateSpec

SUCCESS, FAILURE, STEP = 1000.0, -400.0, -1.0


class ChainEnv(gym.Env):
    def __init__(self, n: int = 6, max_steps: int = 40):
        self.n, self.max_steps = n, max_steps
        self.action_space = gym.spaces.Discrete(4)
        self.observation_space = gym.spaces.Box(0.0, n - 1.0, (1,), np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = 0, 0
        return np.array([float(self.x)]), {"outcome": None, "sim_time": 0.0}

    def step(self, action):
        self.t += 1
        self.x = min(self.n - 1, self.x + 1) if action == 0 else max(0, self.x - 1) if action == 1 else self.x
        done = self.x == self.n - 1
        trunc = not done and self.t >= self.max_steps
        outcome = "success" if done else ("timeout" if trunc else None)
        r = STEP + (SUCCESS if done else 0.0)
        return np.array([float(self.x)]), r, done, trunc, {"outcome": outcome, "sim_time": 3.6 * self.t}


def chain_spec(n: int = 6) -> StateSpec:
    return StateSpec(("x",), np.array([0.0]), np.array([n - 1.0]), {"x": (0,)})


# -- grid soccer --------------------------------------------------------------------------------------------------
W, H = 7, 3  # x in 0..W, y in -H..H; goal mouth at x == W, |y| <= 1
DIRS = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]  # heading k * 45 deg, CCW
NAMES = ("ball_x_ego", "ball_y_ego", "goal_x_ego", "goal_y_ego", "heading", "robot_x", "robot_y", "ball_x", "ball_y")
SCORING = [(3, y) for y in (-1, 0, 1)] + [(4, y) for y in (-2, -1, 0, 1, 2)] + [(5, -1), (5, 1)]


def grid_spec() -> StateSpec:
    low = np.array([-8, -8, -8, -8, -np.pi, 0, -H, 0, -H], dtype=float)
    high = np.array([8, 8, 8, 8, np.pi, W, H, W, H], dtype=float)
    sign = np.array([1, -1, 1, -1, -1, 1, -1, 1, -1], dtype=float)
    return StateSpec(NAMES, low, high, {"ego": (0, 1, 2, 3, 4), "allo": (5, 6, 4, 7, 8)},
                     mirror_perm=np.arange(9), mirror_sign=sign, mirror_half_index=1)


def grid_state(robot: tuple[int, int], k: int, ball: tuple[int, int]) -> np.ndarray:
    th = (k % 8) * np.pi / 4
    th = th - 2 * np.pi if th >= np.pi else th
    c, s = np.cos(th), np.sin(th)

    def ego(p):
        dx, dy = p[0] - robot[0], p[1] - robot[1]
        return c * dx + s * dy, -s * dx + c * dy

    bx, by = ego(ball)
    gx, gy = ego((W + 0.5, 0.0))
    return np.array([bx, by, gx, gy, th, robot[0], robot[1], ball[0], ball[1]], dtype=np.float64)


def grid_next(robot, k, ball, action):
    """Deterministic dynamics: -> (robot, k, ball, outcome or None)."""
    if action in (2, 3):
        return robot, (k - 1) % 8 if action == 2 else (k + 1) % 8, ball, None
    dx, dy = DIRS[k]
    if action == 1:
        dx, dy = -dx, -dy
    nr = (robot[0] + dx, robot[1] + dy)
    if not (0 <= nr[0] <= W and -H <= nr[1] <= H):
        return robot, k, ball, None  # the robot stops at the edge
    if nr == ball:
        nb = (ball[0] + dx, ball[1] + dy)
        if nb[0] >= W and abs(nb[1]) <= 1:
            return nr, k, nb, "success"
        if not (0 <= nb[0] < W and -H <= nb[1] <= H):
            return nr, k, nb, "failure"
        return nr, k, nb, None
    return nr, k, ball, None


class GridSoccerEnv(gym.Env):
    """Push the ball into the goal; training (random situations) or scoring (10 fixed ball positions)."""

    def __init__(self, task: str = "training", max_steps: int = 40):
        self.task, self.max_steps = task, max_steps
        self.action_space = gym.spaces.Discrete(4)
        spec = grid_spec()
        self.observation_space = gym.spaces.Box(spec.low, spec.high, (9,), np.float64)
        self._pos = 0
        self.np_random_seeded = False

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._pos = 0
        options = dict(options or {})
        if self.task == "scoring":
            k = int(options.pop("position", self._pos))
            self._pos = (k + 1) % len(SCORING)
            self.robot, self.k, self.ball = (1, 0), 0, SCORING[k]
        else:
            rng = self.np_random
            while True:
                self.robot = (int(rng.integers(0, W)), int(rng.integers(-H, H + 1)))
                self.ball = (int(rng.integers(1, W - 1)), int(rng.integers(-H + 1, H)))
                if self.robot != self.ball:
                    break
            self.k = int(rng.integers(0, 8))
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}")
        self.t = 0
        return grid_state(self.robot, self.k, self.ball), {"outcome": None, "sim_time": 0.0}

    def step(self, action):
        action = int(action)
        self.t += 1
        self.robot, self.k, self.ball, outcome = grid_next(self.robot, self.k, self.ball, action)
        r = STEP + (SUCCESS if outcome == "success" else FAILURE if outcome == "failure" else 0.0)
        term = outcome is not None
        trunc = not term and self.t >= self.max_steps
        if trunc:
            outcome = "timeout"
        info = {"outcome": outcome, "sim_time": 3.6 * self.t}
        return grid_state(self.robot, self.k, self.ball), r, term, trunc, info


class PlannerTeacher:
    """Shortest successful action sequence by breadth-first search (the grid is deterministic)."""

    def __init__(self, env: GridSoccerEnv):
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        self.plan: deque[int] = deque()

    def reset(self) -> None:
        self.plan.clear()

    def __call__(self, state: np.ndarray) -> int:
        if not self.plan:
            self.plan.extend(self._search())
        return self.plan.popleft() if self.plan else 0

    def _search(self) -> list[int]:
        start = (self.env.robot, self.env.k, self.env.ball)
        prev = {start: None}
        q = deque([start])
        while q:
            node = q.popleft()
            for a in range(4):
                r, k, b, out = grid_next(*node, a)
                nxt = (r, k, b)
                if out == "success":
                    path = [a]
                    while prev[node] is not None:
                        node, act = prev[node]
                        path.append(act)
                    return path[::-1]
                if out is None and nxt not in prev:
                    prev[nxt] = (node, a)
                    q.append(nxt)
        return []


# -- checks of the toys ---------------------------------------------------------------------------------------------
def planner_episodes(n: int, first_seed: int = 100) -> list:
    """`n` successful planner-teacher episodes on the toy grid's training situations, reset seeds from `first_seed`."""
    from imitq.envs import adapt
    from imitq.experiment import run_episode

    env = adapt(GridSoccerEnv("training"))
    teacher = PlannerTeacher(env.env)
    eps, seed = [], first_seed
    while len(eps) < n:
        teacher.reset()
        r = run_episode(env, teacher, seed=seed)
        seed += 1
        if r.outcome == "success":
            r.episode.source = "teacher"
            eps.append(r.episode)
    return eps


def test_toys_pass_gymnasium_checker():
    check_env(GridSoccerEnv("training"), skip_render_check=True)
    check_env(ChainEnv(), skip_render_check=True)


def test_grid_mirror_symmetry_of_dynamics():
    spec = grid_spec()
    rng = np.random.default_rng(0)
    for _ in range(200):
        robot = (int(rng.integers(0, W + 1)), int(rng.integers(-H, H + 1)))
        ball = (int(rng.integers(0, W)), int(rng.integers(-H, H + 1)))
        k = int(rng.integers(0, 8))
        a = int(rng.integers(0, 4))
        ma = {0: 0, 1: 1, 2: 3, 3: 2}[a]
        r1, k1, b1, o1 = grid_next(robot, k, ball, a)
        r2, k2, b2, o2 = grid_next((robot[0], -robot[1]), (-k) % 8, (ball[0], -ball[1]), ma)
        assert o1 == o2 and r2 == (r1[0], -r1[1]) and b2 == (b1[0], -b1[1]) and k2 == (-k1) % 8
        m = spec.mirror(grid_state(robot, k, ball))
        m2 = grid_state((robot[0], -robot[1]), (-k) % 8, (ball[0], -ball[1]))
        m[4] = (m[4] + np.pi) % (2 * np.pi) - np.pi  # heading -pi and pi are the same direction
        np.testing.assert_allclose(m, m2, atol=1e-12)


def test_planner_teacher_scores_every_scoring_position():
    env = GridSoccerEnv("scoring")
    teacher = PlannerTeacher(env)
    for k in range(len(SCORING)):
        s, _ = env.reset(options={"position": k})
        teacher.reset()
        for _ in range(40):
            s, r, term, trunc, info = env.step(teacher(s))
            if term or trunc:
                break
        assert info["outcome"] == "success", k
