"""The hand-coded behaviour through the emulator's head-camera stream: the world model with field-line points against
posts only on the scoring test, and training situations with and without the ready phase.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_hw_head_camera.py [--positions 10] [--speedup 40] [--seed 0]
        [--conditions lines,posts_only]
    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_hw_head_camera.py --task training --episodes 10 [--seed 0]
        [--conditions lines,no_ready]

The whole real-robot chain with the robot's own camera and nothing else: the emulator renders the head camera (the
wide-angle lens) after every action and serves it as MJPEG; `make_robot_env(perception="camera:URL?calib=FILE")` reads
it with `tasks.perception.real.CameraSource` (the calibration file holds the simulated lens's intrinsics and
distortion), which finds the ball, the posts and the field markings' ground points; the robot environment's world
model fuses them with the executed actions' odometry; the hand-coded behaviour acts on the belief; its IR codes go over
the pty to the emulated robot. No ground truth reaches the host (no PERCEIVE), and goals are the belief's (the ball
estimate past the goal line by two standard deviations), as on a robot with no overhead camera.

Conditions (the same emulator seed, run one after the other):
- `lines`: the world model as `make_robot_env` builds it for a head camera (posts, lines and centre circle);
- `posts_only`: the same world model with its line and centre-circle fixes off (`WorldModelParams.field_lines`), so
  the pose comes from the posts and odometry alone (the baseline of the scoring test's ratios);
- `no_ready`: `lines` without the robot environment's ready phase (`WorldModelParams.ready_turns` 0),
  the baseline of the training situations' ratios: a training situation's robot is put down anywhere, so its pose and
  the ball are unknown until seen; without the ready phase an episode whose first frame lacks them cannot start.

Training situations (`--task training`): the emulator draws them (robot and ball anywhere, seeded by `--seed`);
an episode that cannot start (PerceptionError at reset: nothing to act on after the ready phase, or without it)
counts as no goal, and the next situation follows.

Printed per condition: the goals the robot saw and the goals the simulation scored, the mean robot seconds of the
simulation's goals, the belief's position and heading error against the simulation after every action (median and
90th percentile), wall time; then the ratios lines / posts only.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from dataclasses import replace

import numpy as np

from robosapien_io.args import ENV_SEED, Parser, positive_number

os.environ.setdefault("MUJOCO_GL", "egl")

CONDITIONS = {"lines": {}, "posts_only": {"field_lines": False}, "no_ready": {"ready_turns": 0}}  # world-model params


def run(condition: str, positions: int, speedup: float, seed: int, task: str = "scoring_test") -> dict:
    from tasks.behaviors import HandCodedPolicy
    from tasks.hardware import make_robot_env
    from tasks.hardware.emulator import DmControlBackend
    from tasks.hardware.errors import PerceptionError
    from tasks.hardware.executor import MACRO_ACTION_S
    from tasks.hardware.rig import EmulatedRig
    from tasks.hardware.sim_cameras import SimCameras
    from tasks.perception.world_model import WorldModel, WorldModelParams

    backend = DmControlBackend(seed=seed, cameras=SimCameras(views=("head",)))
    tmp = tempfile.TemporaryDirectory()
    rig = EmulatedRig(backend, tmp.name, speedup=speedup)
    try:
        wm = WorldModel(params=replace(WorldModelParams(), **CONDITIONS[condition]))
        env = make_robot_env(rig.url, task=task, perception=rig.camera_spec(), world_model=wm, watchdog_s=None)
        outcomes, sim_outcomes, misses, true_goal_steps, pos_err, head_err = [], [], [], [], [], []
        ready_turns, not_started = [], 0
        t0 = time.perf_counter()
        for k in range(positions):
            policy = HandCodedPolicy()
            try:
                ts = env.reset(position=k) if task == "scoring_test" else env.reset()
            except PerceptionError:  # nothing to act on: the episode cannot start
                not_started += 1
                outcomes.append("not started")
                sim_outcomes.append(None)
                continue
            ready_turns.append(env.ready_turns)
            while not ts.last():
                ts = env.step(policy(ts.observation["state"]))
                truth = backend.physics.robot_pose()
                pos_err.append(100.0 * math.dist(truth[:2], wm.pose[:2]))
                head_err.append(abs(math.degrees(math.remainder(float(wm.pose[2] - truth[2]), 2 * math.pi))))
            outcomes.append(env.outcome)
            sim_outcomes.append(backend._env.task.outcome)
            if backend._env.task.outcome == "success":
                true_goal_steps.append(env.steps)
            elif env.outcome == "success":  # a goal the belief saw and the simulation did not (yet)
                ball = backend.physics.ball_position()
                misses.append(f"position {k}: ball believed at ({wm.ball[0]:.3f}, {wm.ball[1]:.3f}) m, "
                              f"at ({ball[0]:.3f}, {ball[1]:.3f}) m")
        wall = time.perf_counter() - t0
        env.close()
    finally:
        rig.close()
        tmp.cleanup()
    return {"condition": condition, "episodes": positions, "outcomes": outcomes, "sim_outcomes": sim_outcomes,
            "misses": misses,
            "seen_goals": outcomes.count("success"), "goals": len(true_goal_steps),
            "s_per_goal": float(np.mean(true_goal_steps)) * MACRO_ACTION_S if true_goal_steps else math.nan,
            "pos_median_cm": float(np.median(pos_err)) if pos_err else math.nan,
            "pos_p90_cm": float(np.percentile(pos_err, 90)) if pos_err else math.nan,
            "head_median_deg": float(np.median(head_err)) if head_err else math.nan,
            "head_p90_deg": float(np.percentile(head_err, 90)) if head_err else math.nan,
            "not_started": not_started, "ready_turns": float(np.mean(ready_turns)) if ready_turns else math.nan,
            "wall_s": wall}


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="scoring_test", choices=("scoring_test", "training"))
    p.add_argument("--positions", type=int, default=10, help="scoring-test positions (1..10)")
    p.add_argument("--episodes", type=int, default=10, help="training situations (--task training)")
    p.add_argument("--speedup", type=positive_number, default=40.0)
    p.add_argument("--seed", type=ENV_SEED, default=0)
    p.add_argument("--conditions", default=None,
                   help=f"some of {list(CONDITIONS)} (default lines,posts_only; with --task training lines,no_ready)")
    a = p.parse_args(argv)
    training = a.task == "training"
    conditions = (a.conditions or ("lines,no_ready" if training else "lines,posts_only")).split(",")
    n = a.episodes if training else a.positions
    if not conditions or any(c not in CONDITIONS for c in conditions) or not 1 <= a.positions <= 10 or n < 1:
        print(f"bench_hw_head_camera: --conditions must be some of {list(CONDITIONS)}, --positions 1..10 and "
              f"--episodes positive, got {a.conditions!r}, {a.positions}, {a.episodes}", file=sys.stderr)
        return 2
    res = {c: run(c, n, a.speedup, a.seed, a.task) for c in conditions}
    for r in res.values():
        started = f"  started {n - r['not_started']}/{n}, ready turns {r['ready_turns']:.1f} a start" if training else ""
        print(f"{r['condition']:10s} goals {r['goals']}/{r['episodes']} (seen by the robot {r['seen_goals']})  "
              f"{r['s_per_goal']:.1f} s/goal  position error median {r['pos_median_cm']:.1f} cm p90 "
              f"{r['pos_p90_cm']:.1f} cm  heading median {r['head_median_deg']:.1f} p90 {r['head_p90_deg']:.1f} deg  "
              f"wall {r['wall_s']:.0f} s{started}\n  the simulation's outcomes {r['sim_outcomes']}")
        for line in r["misses"]:
            print(f"  a goal the simulation did not score: {line}")
    for a_, b_ in (("lines", "posts_only"), ("lines", "no_ready")):
        if a_ in res and b_ in res:
            li, po = res[a_], res[b_]
            # No goal in the baseline: a ratio of goals is undefined (not the 1.00 that dividing by max(goals, 1) gave).
            goals = f"{li['goals'] / po['goals']:.2f}" if po["goals"] else f"n/a ({li['goals']} against 0)"
            print(f"ratio {a_}/{b_.replace('_', ' ')}: goals {goals}  s/goal "
                  f"{li['s_per_goal'] / po['s_per_goal']:.2f}  position p90 {li['pos_p90_cm'] / po['pos_p90_cm']:.2f}  "
                  f"heading p90 {li['head_p90_deg'] / po['head_p90_deg']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
