"""The ready phase of a robot put down anywhere: how often, how fast and how well it localises.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_ready.py [--seeds 10,11,...] [--starts 20]

Each start is a training situation of `tasks.load("training", perception="camera", start_pose="unknown")`, drawn as
`benchmarks/bench_closed_loop.py --task training` draws it (the task's RNG seeded with 1000 * seed + start), so the
starts are that benchmark's. The reset runs the ready phase (tasks/soccer.py `_get_ready`: turn in place until the
world model is localised and has seen the ball, at most a full circle); no episode is played. The baseline is the same
start reset with the pose given (`start_pose="given"`), interleaved start by start.

Prints: the ready phase's turns a start, the starts never ready after a full circle and the ready beliefs more than
`--wrong` m off the simulator's pose (each with the robot's true pose), the belief's position and heading error at
ready (median / p90), and the wall time of a reset with the ready phase against the baseline's.
"""

from __future__ import annotations

import math
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import tasks  # noqa: E402
from robosapien_io.args import ENV_SEED, SEED_MAX, Parser, comma_separated  # noqa: E402


def _reset(env, seed: int, start: int) -> float:
    env.task.random.seed(1000 * seed + start)  # bench_closed_loop's situation
    t = time.perf_counter()
    env.reset()
    return time.perf_counter() - t


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=comma_separated(ENV_SEED), default="10,11,12,13,14,15,16,17,18,19",
                    help="comma-separated seeds (0-9 are the tuning seeds)")
    ap.add_argument("--starts", type=int, default=20, help="training situations per seed")
    ap.add_argument("--wrong", type=float, default=0.3, help="a ready belief farther off than this (m) is wrong")
    args = ap.parse_args(argv)
    seeds = args.seeds
    if args.starts <= 0 or not args.wrong > 0:
        print(f"bench_ready: --starts and --wrong must be positive, got {args.starts} and {args.wrong}", file=sys.stderr)
        return 2
    if 1000 * max(seeds) + args.starts - 1 > SEED_MAX:  # start k of seed s: 1000 * s + k
        ap.error(f"--seeds: start k of seed s is drawn with seed 1000 * s + k, at most {SEED_MAX}; got seed "
                 f"{max(seeds)} with {args.starts} starts")
    turns: list[int] = []
    never: list[tuple[int, int, list[float]]] = []
    wrong: list[tuple[int, int, list[float], float]] = []
    pos_err: list[float] = []
    head_err: list[float] = []
    wall = {"unknown": 0.0, "given": 0.0}
    for seed in seeds:
        unknown = tasks.load("training", seed=seed, perception="camera", start_pose="unknown")
        given = tasks.load("training", seed=seed, perception="camera")
        # An env's first reset also builds its camera and renderer: done once, untimed (every reset seeds the task's
        # RNG, so the starts are the same), or a short run's ratio is mostly that one-time cost.
        _reset(given, seed, 0)
        _reset(unknown, seed, 0)
        for start in range(args.starts):
            wall["given"] += _reset(given, seed, start)
            wall["unknown"] += _reset(unknown, seed, start)
            task, truth = unknown.task, unknown.physics.robot_pose()
            turns.append(task.ready_turns)
            where = [round(float(v), 2) for v in truth]
            if not task.world_model.ready:
                never.append((seed, start, where))
                continue
            err = float(np.hypot(*(task.world_model.pose[:2] - truth[:2])))
            pos_err.append(100.0 * err)
            head_err.append(abs(math.degrees(math.remainder(float(task.world_model.pose[2] - truth[2]), 2 * math.pi))))
            if err > args.wrong:
                wrong.append((seed, start, where, err))
    n = len(turns)
    print(f"ready phase, camera, training situations; seeds {seeds}, {args.starts} starts each ({n} starts)")
    print(f"turns a start: mean {np.mean(turns):.2f}, at most {max(turns)}")
    print(f"never ready after a full circle: {len(never)} of {n}" + "".join(
        f"\n  seed {s} start {k}: robot at {p}" for s, k, p in never))
    ready = n - len(never)
    print(f"ready but more than {args.wrong} m off: {len(wrong)} of {ready}" + "".join(
        f"\n  seed {s} start {k}: robot at {p}, belief {e:.2f} m off" for s, k, p, e in wrong))
    if pos_err:
        print(f"error at ready: position median {np.median(pos_err):.1f} cm, p90 {np.percentile(pos_err, 90):.1f} cm; "
              f"heading median {np.median(head_err):.1f} deg, p90 {np.percentile(head_err, 90):.1f} deg")
    print(f"wall per reset: {1e3 * wall['unknown'] / n:.0f} ms with the ready phase, {1e3 * wall['given'] / n:.0f} ms "
          f"with the pose given ({wall['unknown'] / wall['given']:.1f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
