"""The hand-coded soccer behaviour: walk around behind the ball, line it up with the goal, dribble it in.

It is the project's counterpart of the paper's hard-coded behaviour [14] and the imitation teacher. It sees only the
27-variable observation (egocentric ball and post measurements), never the simulator.

Run it: `python -m tasks.behaviors [--task scoring_test] [--episodes 10]` prints the success rate and mean duration.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from robosapien_io.args import ENV_SEED, Parser, run_script
from tasks.state import INDEX

WALK_FORWARD, WALK_BACKWARD, TURN_RIGHT, TURN_LEFT = range(4)
_BX, _BY = INDEX["ball_x_ego"], INDEX["ball_y_ego"]
_LX, _LY, _RX, _RY = (INDEX[k] for k in ("left_post_x_ego", "left_post_y_ego", "right_post_x_ego", "right_post_y_ego"))


@dataclass(frozen=True)
class BehaviourParams:
    """Thresholds of the controller (m, rad). Angular tolerances must exceed half a turn primitive (about 15 deg)."""

    behind: float = 0.22  # the robot lines up this far behind the ball, on the goal-ball line
    arrive: float = 0.10  # a waypoint counts as reached within this distance
    clearance: float = 0.30  # radius of the detour around the ball
    orbit_step: float = math.radians(90.0)  # the detour point lies this far further round the ball than the robot
    pass_distance: float = 0.16  # a straight path passing closer than this to the ball is blocked
    too_close: float = 0.13  # a ball this close that is not lined up: step back first
    foot_reach: float = 0.07  # a ball this far sideways still meets a foot
    turn_tolerance: float = math.radians(20.0)  # heading error left uncorrected while walking to a waypoint
    dribble_ball_angle: float = math.radians(20.0)  # dribble while the ball is this close to straight ahead ...
    dribble_line_offset: float = 0.07  # ... the robot this close (m, sideways) to the goal-ball line ...
    dribble_max_dist: float = 0.5  # ... and the ball at most this far
    aim_depth: float = 0.5  # the aim point lies this far behind the goal line, on the goal's centre line


class HandCodedPolicy:
    """Observation -> action controller; deterministic and stateless. Under noisy sensing it acts on the world
    model's belief (tasks/perception/world_model.py), whose filtering and outlier gates keep its decisions steady."""

    def __init__(self, params: BehaviourParams = BehaviourParams()) -> None:
        self.params = params

    def reset(self) -> None:
        """Nothing to reset: the controller keeps no memory between steps."""

    def __call__(self, state: np.ndarray) -> int:
        return self.act(state)

    def act(self, state: np.ndarray) -> int:
        p = self.params
        s = np.asarray(state, dtype=np.float64)
        ball = np.array([s[_BX], s[_BY]])  # egocentric: the robot is at the origin facing +x
        left, right = np.array([s[_LX], s[_LY]]), np.array([s[_RX], s[_RY]])
        # Aim behind the goal line, not at the goal's centre on it: near the goal the aim would swing wildly.
        width = right - left
        into_goal = np.array([-width[1], width[0]]) / max(float(np.hypot(*width)), 1e-9)
        goal = 0.5 * (left + right) + into_goal * p.aim_depth
        u = (goal - ball) / max(float(np.hypot(*(goal - ball))), 1e-9)  # unit vector ball -> goal
        perp = np.array([-u[1], u[0]])
        along = float(-ball @ u)  # the robot's position along the goal-ball line; < 0 is behind the ball
        across = float(-ball @ perp)  # ... and sideways from it
        ball_dist = float(np.hypot(*ball))
        ball_angle = math.atan2(ball[1], ball[0])

        lined_up = along < 0 and abs(across) < p.dribble_line_offset
        # Ahead: within the dribble cone, or (close up) in front of one of the feet.
        ahead = ball[0] > 0 and abs(ball[1]) < max(p.foot_reach, math.tan(p.dribble_ball_angle) * ball[0])
        if lined_up and ahead and ball_dist < p.dribble_max_dist:
            return WALK_FORWARD
        if ball_dist < p.too_close and abs(ball_angle) < math.radians(60):
            return WALK_BACKWARD  # room to turn without knocking the ball

        behind = ball - u * p.behind
        target = behind
        if along > -p.behind and _segment_distance(np.zeros(2), behind, ball) < p.pass_distance:
            # The ball blocks the way: go round it on the robot's side, aiming at the point of the circle of radius
            # `clearance` that lies `orbit_step` further round the ball (towards the behind point) than the robot.
            # A fixed point beside the ball is reached in a step or overshot, and near it the robot turned back and
            # forth; a point that moves on with the robot makes every step progress round the ball.
            rel = -ball  # the robot, seen from the ball
            side = 1.0 if across >= 0 else -1.0
            round_angle = abs(math.atan2(float(rel @ perp), float(rel @ u)))  # 0: between ball and goal, pi: behind
            aim = side * max(math.pi / 2, min(round_angle + p.orbit_step, math.pi))
            detour = ball + p.clearance * (math.cos(aim) * u + math.sin(aim) * perp)
            if np.hypot(*detour) > p.arrive:
                target = detour
        if target is behind and np.hypot(*behind) < p.arrive:
            # In position: face the ball; the dribble rule takes over once it is ahead.
            return _turn_towards(ball_angle) if abs(ball_angle) > p.turn_tolerance else WALK_FORWARD
        angle = math.atan2(target[1], target[0])
        if abs(angle) > p.turn_tolerance:
            return _turn_towards(angle)
        return WALK_FORWARD


def _turn_towards(angle: float) -> int:
    return TURN_LEFT if angle > 0 else TURN_RIGHT


def _segment_distance(a: np.ndarray, b: np.ndarray, point: np.ndarray) -> float:
    """Distance from `point` to the segment a-b."""
    ab = b - a
    t = float(np.clip((point - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
    return float(np.hypot(*(a + t * ab - point)))


def run_episodes(task: str = "scoring_test", episodes: int = 10, seed: int = 0,
                 policy: HandCodedPolicy | None = None, **task_kwargs: Any) -> dict:
    """Run the policy on `episodes` episodes of a gymnasium task; returns success rate, durations and outcomes.

    `task_kwargs` go to the task (`perception`, `variation`, ...). The result adds `wall_per_action_s`.
    """
    import time

    import gymnasium as gym

    from tasks import GYM_IDS

    policy = policy or HandCodedPolicy()
    env = gym.make(GYM_IDS[task], **task_kwargs)
    actions = 0
    start = time.perf_counter()
    outcomes, durations = [], []
    obs, info = env.reset(seed=seed)
    for _ in range(episodes):
        policy.reset()
        while True:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            actions += 1
            if terminated or truncated:
                break
        outcomes.append(info["outcome"])
        durations.append(info["sim_time"])
        obs, info = env.reset()
    wall = time.perf_counter() - start
    env.close()
    ok = [d for o, d in zip(outcomes, durations, strict=True) if o == "success"]
    return {"task": task, "episodes": episodes, "seed": seed, "success_rate": len(ok) / episodes,
            "mean_success_duration_s": float(np.mean(ok)) if ok else None, "outcomes": outcomes,
            "durations_s": durations, "wall_per_action_s": wall / max(actions, 1)}


def main(argv: list[str] | None = None) -> int:
    from tasks import TASK_NAMES
    from tasks.soccer import PERCEPTION_MODES, START_POSES

    parser = Parser(prog="python -m tasks.behaviors",
                    description="Score the hand-coded behaviour.")
    parser.add_argument("--task", choices=TASK_NAMES, default="scoring_test")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=ENV_SEED, default=0, help="the first episode's reset seed (default 0)")
    parser.add_argument("--perception", choices=PERCEPTION_MODES, default="ground_truth")
    parser.add_argument("--variation", default=None, help="a preset name or a JSON file (tasks.variation)")
    parser.add_argument("--start-pose", choices=START_POSES, default=START_POSES[0],
                        help="unknown: the world model is not given the start; a ready phase turns the robot first")
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON")
    args = parser.parse_args(argv)
    if args.episodes <= 0:
        parser.error(f"--episodes must be positive, got {args.episodes}")
    kwargs: dict[str, Any] = {"perception": args.perception, "start_pose": args.start_pose}
    from tasks.soccer import check_start_pose
    from tasks.variation import Variation, load_variation

    try:
        if args.variation is not None:
            kwargs["variation"] = load_variation(args.variation)
        check_start_pose(args.start_pose, args.perception, Variation.coerce(kwargs.get("variation")))
    except ValueError as e:
        print(f"tasks.behaviors: {e}", file=sys.stderr)
        return 2
    result = run_episodes(args.task, args.episodes, args.seed, **kwargs)
    if args.json:
        print(json.dumps(result))
    else:
        mean = result["mean_success_duration_s"]
        print(f"{args.task}: success rate {result['success_rate']:.0%} over {args.episodes} episodes; "
              + (f"mean successful duration {mean:.1f} s" if mean is not None else "no success"))
        print("outcomes:", ", ".join(str(o) for o in result["outcomes"]))
        print(f"wall time per macro action: {1e3 * result['wall_per_action_s']:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_script(main))
