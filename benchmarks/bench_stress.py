"""Physics stress test: episodes with every variation factor at an end of its accepted range.

    python benchmarks/bench_stress.py [--episodes 500] [--actions 12] [--seed 0] [--baseline 100]

Each episode is a training situation played by the hand-coded behaviour on ground truth for at most `--actions`
macro actions. Every physical factor of `tasks.variation.Variation` (friction, ball mass, ball damping, actuator
strength, timing) is set to its largest accepted spread and drawn at one of the two ends of [1 - v, 1 + v]
(`variation_draw="extremes"`), so the episodes cover the corners of the accepted box. Prints:
- the number of divergences (`PhysicsError`), which must be 0, and the falls;
- each primitive's displacement (mean and standard deviation of dx, dy in the robot's frame at the action's start, and
  dyaw), under stress and in a nominal baseline of `--baseline` episodes from the same run, with the ratio of the
  standard deviations;
- the longest a macro action moved the trunk, under stress and nominal, against `tasks.soccer.WALK_PER_ACTION_MAX`
  (the bound `TIME_LIMIT_MAX` is derived from);
- wall time per macro action under stress against the baseline.
"""

from __future__ import annotations

import math
import os
import sys
import time

from robosapien_io.args import SEED_MAX, Parser, int_in

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from dm_control.rl import control  # noqa: E402

import tasks  # noqa: E402
from tasks.behaviors import HandCodedPolicy  # noqa: E402
from tasks.gait import ACTION_NAMES, MACRO_DURATION  # noqa: E402
from tasks.soccer import TIME_LIMIT_MAX, WALK_PER_ACTION_MAX  # noqa: E402
from tasks.variation import MAX_SPREAD, Variation  # noqa: E402

STRESS = Variation(**MAX_SPREAD)


def run(episodes: int, actions: int, seed: int, variation: Variation, draw: str) -> dict:
    """Play `episodes` short episodes; returns divergences, falls, per-action displacements and wall time."""
    env = tasks.load("training", seed=seed, variation=variation, variation_draw=draw,
                     time_limit=actions * MACRO_DURATION)
    policy = HandCodedPolicy()
    moves: list[list[tuple[float, float, float]]] = [[] for _ in ACTION_NAMES]
    diverged, falls, steps, longest = 0, 0, 0, 0.0
    start = time.perf_counter()
    for _ in range(episodes):
        ts = env.reset()
        while not ts.last():
            a = policy(ts.observation["state"])
            before = env.physics.robot_pose()
            try:
                ts = env.step(a)
            except control.PhysicsError:
                diverged += 1
                break
            steps += 1
            after = env.physics.robot_pose()
            c, s = math.cos(before[2]), math.sin(before[2])
            d = after[:2] - before[:2]
            longest = max(longest, math.hypot(*d))
            dyaw = (after[2] - before[2] + math.pi) % (2 * math.pi) - math.pi
            moves[a].append((c * d[0] + s * d[1], -s * d[0] + c * d[1], dyaw))
        falls += env.task.outcome == "fall"
    wall = time.perf_counter() - start
    return {"diverged": diverged, "falls": falls, "steps": steps, "wall_per_action": wall / max(steps, 1), "longest": longest,
            "moves": [np.array(m).reshape(-1, 3) for m in moves]}


def main(argv: list[str] | None = None) -> int:
    parser = Parser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--actions", type=int, default=12, help="macro actions per episode at most")
    parser.add_argument("--baseline", type=int, default=100, help="nominal episodes for the baseline")
    parser.add_argument("--seed", type=int_in(0, SEED_MAX - 1), default=0, help="the baseline's; the stress run takes seed + 1")
    args = parser.parse_args(argv)
    for name in ("episodes", "actions", "baseline"):
        if getattr(args, name) <= 0:
            print(f"bench_stress: --{name} must be positive, got {getattr(args, name)}", file=sys.stderr)
            return 2
    most = round(TIME_LIMIT_MAX / MACRO_DURATION)  # an episode's time limit is --actions macro actions
    if args.actions > most:
        print(f"bench_stress: --actions must be at most {most} (tasks.soccer.TIME_LIMIT_MAX), got {args.actions}",
              file=sys.stderr)
        return 2
    print(f"stress variation (each factor at 1 -/+ v): {STRESS}")
    base = run(args.baseline, args.actions, args.seed, Variation(), "uniform")
    stress = run(args.episodes, args.actions, args.seed + 1, STRESS, "extremes")
    print(f"stress: {args.episodes} episodes, {stress['steps']} macro actions: divergences {stress['diverged']}, "
          f"falls {stress['falls']}")
    print(f"nominal baseline: {args.baseline} episodes, {base['steps']} macro actions: divergences {base['diverged']}, "
          f"falls {base['falls']}")
    print("| action | n stress / nominal | dx cm mean +- std (stress) | nominal | dy cm std stress / nominal | "
          "dyaw deg mean +- std (stress) | nominal | std ratio dx / dyaw |")
    print("|---|---|---|---|---|---|---|---|")
    for k, name in enumerate(ACTION_NAMES):
        s, b = stress["moves"][k], base["moves"][k]
        if len(s) < 2 or len(b) < 2:
            print(f"| {k} {name} | {len(s)} / {len(b)} | too few samples | | | | | |")
            continue
        sm, ss, bm, bs = s.mean(0), s.std(0), b.mean(0), b.std(0)
        print(f"| {k} {name} | {len(s)} / {len(b)} | {100 * sm[0]:+.1f} +- {100 * ss[0]:.1f} | "
              f"{100 * bm[0]:+.1f} +- {100 * bs[0]:.1f} | {100 * ss[1]:.1f} / {100 * bs[1]:.1f} | "
              f"{math.degrees(sm[2]):+.1f} +- {math.degrees(ss[2]):.1f} | {math.degrees(bm[2]):+.1f} +- "
              f"{math.degrees(bs[2]):.1f} | {ss[0] / max(bs[0], 1e-9):.1f} / {ss[2] / max(bs[2], 1e-9):.1f} |")
    print(f"longest trunk move in one macro action: stress {100 * stress['longest']:.1f} cm, nominal "
          f"{100 * base['longest']:.1f} cm, bound WALK_PER_ACTION_MAX {100 * WALK_PER_ACTION_MAX:.0f} cm (stress at "
          f"{stress['longest'] / WALK_PER_ACTION_MAX:.2f} of it)")
    print(f"wall time per macro action: stress {1e3 * stress['wall_per_action']:.1f} ms, nominal "
          f"{1e3 * base['wall_per_action']:.1f} ms, ratio {stress['wall_per_action'] / base['wall_per_action']:.2f}")
    return 1 if stress["diverged"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
