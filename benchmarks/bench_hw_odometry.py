"""The world model's odometry on a robot that walks other than the model: its own calibration against the model's table.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_hw_odometry.py [--robots fast,slow] [--positions 10]
        [--speedup 40] [--seed 0] [--repeats 5]

A hobbyist's RoboSapien does not walk the model's primitives (walk_forward 12.6 cm, turns 32 deg): its strides and
turns differ with the toy, the floor and the batteries. Each robot here is the emulator's simulation walking another
gait (`ROBOTS`: `tasks.gait.GaitParams`), played through the whole head-camera chain of `bench_hw_head_camera.py`: the
emulator serves the head camera as MJPEG, `make_robot_env(perception="camera:...")` detects the ball, posts and field
markings, the world model fuses them with the executed actions' odometry, and the hand-coded behaviour acts on the
belief. Two conditions per robot, the same emulator seed:
- `model table`: the world model's default odometry, `tasks.perception.world_model.PRIMITIVE_ODOMETRY`;
- `calibrated`: `make_robot_env(odometry=FILE)`, FILE a calibration document (`tasks.hardware.calibrate`'s schema)
  of `--repeats` samples per primitive from randomised starts (`tasks.calibrate.measure_primitives` on the robot's
  gait: what `calibrate --tracker` measures on the robot, without the tracker's error).

Printed per robot and condition: the goals the simulation scored and the robot saw, the mean robot seconds per goal,
the belief's position and heading error after every action (median, 90th percentile), the fixes the gates refused
and the kidnap re-initialisations; then the ratios calibrated / model table.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

# The robots: gaits whose primitives differ from the model's (measured with `python -m tasks.calibrate`'s function,
# 20 starts each): `fast` walks 19.3 cm and turns 41 deg, `slow` walks 6.9 cm and turns 25 deg; `nominal` is the model.
ROBOTS = {
    "nominal": {},
    "fast": {"stride_forward": 0.12, "stride_backward": 0.08, "turn": 0.085},
    "slow": {"stride_forward": 0.06, "turn": 0.05},
}
CONDITIONS = ("model table", "calibrated")


def calibration_file(gait: dict, repeats: int, seed: int, folder: str) -> Path:
    """The calibration file of the robot walking `gait` (`tasks.calibrate.calibration_document`)."""
    from robosapien_io import atomic
    from tasks.calibrate import calibration_document
    from tasks.gait import GaitParams

    return atomic.write_json(Path(folder) / "calib.json", calibration_document(GaitParams(**gait), repeats, seed))


def run(robot: str, condition: str, positions: int, speedup: float, seed: int, repeats: int) -> dict:
    from tasks.behaviors import HandCodedPolicy
    from tasks.gait import GaitParams
    from tasks.hardware import make_robot_env
    from tasks.hardware.emulator import DmControlBackend
    from tasks.hardware.executor import MACRO_ACTION_S
    from tasks.hardware.rig import EmulatedRig
    from tasks.hardware.sim_cameras import SimCameras

    gait = ROBOTS[robot]
    backend = DmControlBackend(seed=seed, cameras=SimCameras(views=("head",)), gait_params=GaitParams(**gait))
    with tempfile.TemporaryDirectory() as tmp, EmulatedRig(backend, tmp, speedup=speedup) as rig:
        odometry = calibration_file(gait, repeats, seed, tmp) if condition == "calibrated" else None
        env = make_robot_env(rig.url, task="scoring_test", perception=rig.camera_spec(), odometry=odometry,
                             watchdog_s=None)
        wm = env.world_model
        goal_steps, seen, pos_err, head_err, refused, kidnaps = [], 0, [], [], 0, 0
        t0 = time.perf_counter()
        for k in range(positions):
            policy = HandCodedPolicy()
            ts = env.reset(position=k)
            while not ts.last():
                ts = env.step(policy(ts.observation["state"]))
                truth = backend.physics.robot_pose()
                pos_err.append(100.0 * math.dist(truth[:2], wm.pose[:2]))
                head_err.append(abs(math.degrees(math.remainder(float(wm.pose[2] - truth[2]), 2 * math.pi))))
            seen += env.outcome == "success"
            refused, kidnaps = refused + wm.rejections, kidnaps + wm.kidnaps
            if backend._env.task.outcome == "success":
                goal_steps.append(env.steps)
        wall = time.perf_counter() - t0
        env.close()
    return {"robot": robot, "condition": condition, "episodes": positions, "goals": len(goal_steps), "seen": seen,
            "s_per_goal": float(np.mean(goal_steps)) * MACRO_ACTION_S if goal_steps else math.nan,
            "pos_median_cm": float(np.median(pos_err)), "pos_p90_cm": float(np.percentile(pos_err, 90)),
            "head_median_deg": float(np.median(head_err)), "head_p90_deg": float(np.percentile(head_err, 90)),
            "refused": refused, "kidnaps": kidnaps, "wall_s": wall}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robots", default="fast,slow", help=f"some of {list(ROBOTS)} (default fast,slow)")
    p.add_argument("--positions", type=int, default=10, help="scoring-test positions (1..10)")
    p.add_argument("--speedup", type=float, default=40.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeats", type=int, default=5, help="calibration samples per primitive (calibrate's default 5)")
    a = p.parse_args(argv)
    robots = a.robots.split(",")
    if any(r not in ROBOTS for r in robots) or not 1 <= a.positions <= 10 or a.repeats < 2:
        print(f"bench_hw_odometry: --robots must be some of {list(ROBOTS)}, --positions 1..10, --repeats >= 2; got "
              f"{a.robots!r}, {a.positions}, {a.repeats}", file=sys.stderr)
        return 2
    print(f"bench_hw_odometry: {time.strftime('%Y-%m-%d')}, seed {a.seed}, {a.positions} scoring positions, "
          f"calibration of {a.repeats} samples per primitive")
    for robot in robots:
        res = {c: run(robot, c, a.positions, a.speedup, a.seed, a.repeats) for c in CONDITIONS}
        for r in res.values():
            print(f"{robot:8s} {r['condition']:12s} goals {r['goals']}/{r['episodes']} (seen {r['seen']})  "
                  f"{r['s_per_goal']:.1f} s/goal  position error median {r['pos_median_cm']:.1f} cm p90 "
                  f"{r['pos_p90_cm']:.1f} cm  heading median {r['head_median_deg']:.1f} p90 {r['head_p90_deg']:.1f} deg"
                  f"  refused {r['refused']} kidnaps {r['kidnaps']}  wall {r['wall_s']:.0f} s")
        base, cal = res["model table"], res["calibrated"]
        print(f"{robot:8s} calibrated / model table: goals {cal['goals']}/{base['goals']}, s/goal "
              f"{cal['s_per_goal'] / base['s_per_goal']:.3f}, position error median "
              f"{cal['pos_median_cm'] / base['pos_median_cm']:.3f}, p90 {cal['pos_p90_cm'] / base['pos_p90_cm']:.3f}",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
