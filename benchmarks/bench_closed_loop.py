"""Perception judged by what the robot does with it: the hand-coded behaviour on the scoring test, per sensing mode.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_closed_loop.py [--seeds 10,11,12,13,14] [--conditions ...]
        [--task scoring_test|training] [--episodes 20]

Conditions (each the ten scoring-test positions per seed, or `--episodes` training situations per seed, the same
situations for every condition, interleaved episode by episode so that a busy machine slows all of them alike):
- `ground_truth`: the simulator's state (the baseline of every ratio);
- `camera`: `perception="camera"`: one head-camera frame per macro action, detections fused by the world model
  (tasks/perception/world_model.py) with the executed action's odometry; the simulator's pose is not used;
- `camera_posts_only`: the same, with the world model's field-line and centre-circle fixes switched off;
- `camera_no_blue`, `camera_posts_only_no_blue`: the two above without the own (blue) goal's posts as landmarks
  (the yellow posts only);
- `noise`: the `measurement_noise` preset (5 cm, 0.08 rad) on field-frame measurements of the robot and the ball, as an
  overhead tracker gives them, fused by the same world model;
- `camera_noise`: the camera with the `camera_noise` preset on its egocentric detections;
- `camera_unknown_start`: `camera` with `start_pose="unknown"`: the world model is not given the start pose, and a
  ready phase turns the robot until it is localised and has seen the ball (not part of the episode), as the robot
  environment does for a robot put down anywhere.
A condition without randomness (ground truth, camera) is the same for every seed and runs on the first one only.

Prints per condition: successes, mean successful duration and its ratio to ground truth, wall time per macro action
of the episodes and its ratio to ground truth; for camera conditions the split of the time per macro action run (the
resets and ready phases included) into physics, rendering, detection and filter; the ready phase's turns; the
localisation error along the episodes (the belief's pose against the simulator's, every macro action; for camera
conditions also over the actions after which no yellow post was in view); and the cost of one filter step on
synthetic measurements against one rendering, measured in the same run.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections import defaultdict
from dataclasses import replace

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import tasks  # noqa: E402
from robosapien_io.args import ENV_SEED, SEED_MAX, Parser, comma_separated  # noqa: E402
from tasks.behaviors import HandCodedPolicy  # noqa: E402
from tasks.perception.world_model import WorldModel  # noqa: E402

CONDITIONS = {
    "ground_truth": {},
    "camera": {"perception": "camera"},
    "camera_posts_only": {"perception": "camera"},
    "camera_no_blue": {"perception": "camera"},
    "camera_posts_only_no_blue": {"perception": "camera"},
    "noise": {"variation": "measurement_noise"},
    "camera_noise": {"perception": "camera", "variation": "camera_noise"},
    "camera_unknown_start": {"perception": "camera", "start_pose": "unknown"},
}
WORLD_MODEL = {  # world-model parameters that differ from the defaults
    "camera_posts_only": {"field_lines": False},
    "camera_no_blue": {"own_goal_posts": False},
    "camera_posts_only_no_blue": {"field_lines": False, "own_goal_posts": False},
}
POSITIONS = 10


def _timed(fn, bucket: dict[str, float], key: str):
    def wrapper(*args, **kwargs):
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            bucket[key] += time.perf_counter() - t
    return wrapper


def _instrument(env, clock: dict[str, float]) -> None:
    """Time the camera's rendering, its detection and the world model's steps (benchmark-only wrappers)."""
    task = env.task
    if task.camera is not None:
        cam = task.camera
        cam.render = _timed(cam.render, clock, "render")
        cam.ego_measurements = _timed(cam.ego_measurements, clock, "render+detect")
    wm = task.world_model
    if wm is not None:
        wm.update = _timed(wm.update, clock, "filter")
        wm.predict = _timed(wm.predict, clock, "filter")


def _localisation_error(env, out: dict[str, list[float]]) -> None:
    """The belief's pose error now (cm, deg), read against the simulator's pose (the benchmark's ground truth)."""
    wm = env.task.world_model
    if wm is None:
        return
    truth = env.physics.robot_pose()
    pos = 100.0 * float(np.hypot(*(wm.pose[:2] - truth[:2])))
    head = abs(math.degrees(math.remainder(float(wm.pose[2] - truth[2]), 2.0 * math.pi)))
    out["pos"].append(pos)
    out["head"].append(head)
    ego = env.task.camera.last_ego if env.task.camera is not None else None
    if ego is not None and ego.left_post is None and ego.right_post is None:
        out["pos_blind"].append(pos)
        out["head_blind"].append(head)


def filter_step_cost(n: int = 2000, seed: int = 0) -> float:
    """Seconds per world-model step (odometry, a ball, two posts and 40 points of the halfway line) on synthetic
    measurements."""
    rng = np.random.default_rng(seed)
    wm = WorldModel()
    wm.reset(robot_pose=(-0.6, 0.0, 0.0))
    zs = rng.normal(0.0, 0.02, (n, 6)) + np.array([0.5, 0.1, 2.8, 0.75, 2.8, -0.75])
    line = np.stack([np.full(40, 0.6), np.linspace(-1.0, 1.0, 40)], axis=1)  # the halfway line, 0.6 m ahead
    start = time.perf_counter()
    for k in range(n):
        wm.update(odometry=int(k % 4 == 2) * 2, ball_ego=zs[k, :2], left_post_ego=zs[k, 2:4], right_post_ego=zs[k, 4:],
                  line_points_ego=line + rng.normal(0.0, 0.015, line.shape))
        if k % 50 == 0:
            wm.reset(robot_pose=(-0.6, 0.0, 0.0))
    return (time.perf_counter() - start) / n


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=comma_separated(ENV_SEED), default="10,11,12,13,14",
                    help="comma-separated seeds (0-9 were used for tuning)")
    ap.add_argument("--conditions", default="ground_truth,camera,noise", help=f"some of {list(CONDITIONS)}")
    ap.add_argument("--task", default="scoring_test", choices=tasks.TASK_NAMES)
    ap.add_argument("--episodes", type=int, default=20, help="training situations per seed (--task training)")
    args = ap.parse_args(argv)
    if args.episodes <= 0:
        print(f"bench_closed_loop: --episodes must be positive, got {args.episodes}", file=sys.stderr)
        return 2
    seeds = args.seeds
    if args.task == "training" and 1000 * max(seeds) + args.episodes - 1 > SEED_MAX:  # situation k: 1000 * seed + k
        ap.error(f"--seeds: training situation k of seed s is drawn with seed 1000 * s + k, at most {SEED_MAX}; "
                 f"got seed {max(seeds)} with {args.episodes} episodes")
    conditions = args.conditions.split(",")
    unknown = [c for c in conditions if c not in CONDITIONS]
    if unknown or "ground_truth" not in conditions:
        print(f"bench_closed_loop: --conditions must include ground_truth and be some of {list(CONDITIONS)}, got "
              f"{args.conditions!r}", file=sys.stderr)
        return 2
    durations: dict[str, list[float]] = defaultdict(list)
    episodes: dict[str, int] = defaultdict(int)
    clocks: dict[str, dict[str, float]] = {c: defaultdict(float) for c in conditions}
    loc: dict[str, dict[str, list[float]]] = {c: defaultdict(list) for c in conditions}
    turns: dict[str, list[int]] = defaultdict(list)  # the ready phase's turns, a start
    not_ready: dict[str, int] = defaultdict(int)
    training = args.task == "training"
    for i, seed in enumerate(seeds):
        envs = {}
        for c in conditions:
            deterministic = "variation" not in CONDITIONS[c]
            if deterministic and i > 0 and not training:
                continue
            envs[c] = tasks.load(args.task, seed=seed, **CONDITIONS[c])
        for pos in range(args.episodes if training else POSITIONS):
            for c, env in envs.items():
                if training:
                    env.task.random.seed(1000 * seed + pos)  # the same situation (and noise) for every condition
                else:
                    env.task.select_position(pos)
                policy = HandCodedPolicy()
                clock = clocks[c]
                t = time.perf_counter()
                ts = env.reset()
                if not getattr(env, "_timed", False):  # the camera and world model exist after the first reset
                    _instrument(env, clock)
                    env._timed = True
                    if c in WORLD_MODEL:
                        env.task.world_model.params = replace(env.task.world_model.params, **WORLD_MODEL[c])
                else:  # the resets after the first, when their frames and filter steps are timed too
                    clock["reset"] += time.perf_counter() - t
                    clock["timed_turns"] += env.task.ready_turns
                turns[c].append(env.task.ready_turns)
                not_ready[c] += env.task.world_model is not None and not env.task.world_model.ready
                while not ts.last():
                    _localisation_error(env, loc[c])
                    a = policy(ts.observation["state"])
                    t = time.perf_counter()
                    ts = env.step(a)
                    clock["step"] += time.perf_counter() - t
                    clock["actions"] += 1
                episodes[c] += 1
                if env.task.outcome == "success":
                    durations[c].append(float(env.physics.data.time))
    base = clocks["ground_truth"]
    base_wall = base["step"] / base["actions"]
    base_dur = float(np.mean(durations["ground_truth"])) if durations["ground_truth"] else math.nan
    where = f"{args.episodes} training situations per seed" if training else "scoring test"
    print(f"{where}, hand-coded behaviour; seeds {seeds} (randomless conditions on seed {seeds[0]} only)"
          if not training else f"{where}, hand-coded behaviour; seeds {seeds}")
    print("| condition | success | mean successful duration (s) | duration / ground truth | wall per action (ms) | "
          "wall / ground truth |")
    print("|---|---|---|---|---|---|")
    for c in conditions:
        ok, n, clock = durations[c], episodes[c], clocks[c]
        mean = float(np.mean(ok)) if ok else math.nan
        wall = clock["step"] / clock["actions"]
        print(f"| {c} | {len(ok)}/{n} | {mean:.1f} | {mean / base_dur:.2f} | {1e3 * wall:.1f} | "
              f"{wall / base_wall:.2f} |")
    print("| condition | position error median / p90 (cm) | heading error median / p90 (deg) | "
          "with no yellow post in view: position / heading p90 (share of actions) |")
    print("|---|---|---|---|")
    for c in conditions:
        e = {k: np.asarray(v) for k, v in loc[c].items()}
        if "pos" not in e:
            continue
        blind = f"{np.percentile(e['pos_blind'], 90):.1f} / {np.percentile(e['head_blind'], 90):.1f} " \
                f"({len(e['pos_blind']) / len(e['pos']):.0%})" if len(e.get("pos_blind", [])) else "-"
        print(f"| {c} | {np.median(e['pos']):.1f} / {np.percentile(e['pos'], 90):.1f} | "
              f"{np.median(e['head']):.1f} / {np.percentile(e['head'], 90):.1f} | {blind} |")
    for c in conditions:
        clock = clocks[c]
        if CONDITIONS[c].get("start_pose") == "unknown":
            print(f"{c}: ready phase {np.mean(turns[c]):.1f} turns a start (at most {max(turns[c])}), "
                  f"{not_ready[c]} of {episodes[c]} starts not ready after it")
        if "render" not in clock:
            continue
        # Over every macro action run, the ready phase's turns and the resets' frames included. Every env's first
        # reset is left out (it builds the camera): with one episode per env no reset is timed, and the keys of the
        # timed resets are not in the clock (read before the loop: a defaultdict grows on a read).
        resets_timed = "reset" in clock
        counted = clock["actions"] + clock["timed_turns"]
        per = {k: 1e3 * v / counted for k, v in clock.items()}
        wall = per["step"] + per.get("reset", 0.0)
        detect = per["render+detect"] - per["render"]
        print(f"{c}: per macro action {wall:.1f} ms = physics and the rest "
              f"{wall - per['render+detect'] - per['filter']:.1f} + render {per['render']:.1f} "
              f"+ detection {detect:.1f} + filter {per['filter']:.2f}"
              + ("" if resets_timed else " (episodes only: no reset timed, each env's first is left out)"))
    step = filter_step_cost()
    render = next((clocks[c]["render"] / clocks[c]["actions"] for c in conditions if "render" in clocks[c]), math.nan)
    print(f"filter step on synthetic measurements: {1e6 * step:.0f} us; one rendering in this run: "
          f"{1e3 * render:.1f} ms; ratio render / filter step {render / step:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
