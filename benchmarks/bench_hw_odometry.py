"""The world model's odometry on a robot that walks other than the model: its own calibration against the model's table.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_hw_odometry.py [--robots fast,slow] [--positions 10]
        [--speedup 40] [--seed 0] [--repeats 5] [--conditions 'model table,calibrated']
    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_hw_odometry.py --task training --episodes 10 --robots slow
        --conditions calibrated-11-turns,calibrated

A hobbyist's RoboSapien does not walk the model's primitives (walk_forward 12.6 cm, turns 32 deg): its strides and
turns differ with the toy, the floor and the batteries. Each robot here is the emulator's simulation walking another
gait (`ROBOTS`: `tasks.gait.GaitParams`), played through the whole head-camera chain of `bench_hw_head_camera.py`: the
emulator serves the head camera as MJPEG, `make_robot_env(perception="camera:...")` detects the ball, posts and field
markings, the world model fuses them with the executed actions' odometry, and the hand-coded behaviour acts on the
belief. Conditions per robot (`--conditions`; the same emulator seed):
- `model table`: the world model's default odometry, `tasks.perception.world_model.PRIMITIVE_ODOMETRY`;
- `calibrated`: the world model that `make_robot_env(odometry=FILE)` makes, predicting with `load_odometry(FILE)`,
  FILE a calibration document (`tasks.hardware.calibrate`'s schema) of `--repeats` samples per primitive from
  randomised starts (`tasks.calibrate.calibration_document` on the robot's gait: what `calibrate --tracker` measures
  on the robot, without the tracker's error); its ready phase turns at most a full circle of the calibrated turn;
- `calibrated-11-turns`: the same with the ready phase's 11 turns of the model's full circle (training situations:
  `--task training`, where the robot is put down anywhere and a ready phase finds it first).

Printed per robot and condition: the goals the simulation scored and the robot saw, the mean robot seconds per goal,
the belief's position and heading error after every action (median, 90th percentile), the fixes the gates refused
and the kidnap re-initialisations (and with `--task training` the episodes that could start); then the ratios of each
condition to the first.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from robosapien_io.args import ENV_SEED, Parser, positive_number

os.environ.setdefault("MUJOCO_GL", "egl")

# The robots: gaits whose primitives differ from the model's (measured with `python -m tasks.calibrate`'s function,
# 20 starts each): `fast` walks 19.3 cm and turns 41 deg, `slow` walks 6.9 cm and turns 25 deg; `nominal` is the model.
ROBOTS = {
    "nominal": {},
    "fast": {"stride_forward": 0.12, "stride_backward": 0.08, "turn": 0.085},
    "slow": {"stride_forward": 0.06, "turn": 0.05},
}
# condition -> (predict with the robot's calibration, the ready phase's most turns: None for a full circle of the
# odometry's turn_left)
CONDITIONS = {"model table": (False, None), "calibrated": (True, None), "calibrated-11-turns": (True, 11)}


def calibration_file(gait: dict, repeats: int, seed: int, folder: str) -> Path:
    """The calibration file of the robot walking `gait` (`tasks.calibrate.calibration_document`)."""
    from robosapien_io import atomic
    from tasks.calibrate import calibration_document
    from tasks.gait import GaitParams

    return atomic.write_json(Path(folder) / "calib.json", calibration_document(GaitParams(**gait), repeats, seed))


def run(robot: str, condition: str, episodes: int, speedup: float, seed: int, repeats: int,
        task: str = "scoring_test") -> dict:
    from tasks.behaviors import HandCodedPolicy
    from tasks.gait import GaitParams
    from tasks.hardware import make_robot_env
    from tasks.hardware.calibrate import load_odometry
    from tasks.hardware.emulator import DmControlBackend
    from tasks.hardware.errors import PerceptionError
    from tasks.hardware.executor import MACRO_ACTION_S
    from tasks.hardware.rig import EmulatedRig
    from tasks.hardware.sim_cameras import SimCameras
    from tasks.perception.world_model import WorldModel, WorldModelParams

    gait = ROBOTS[robot]
    calibrated, ready_turns = CONDITIONS[condition]
    backend = DmControlBackend(seed=seed, cameras=SimCameras(views=("head",)), gait_params=GaitParams(**gait))
    with tempfile.TemporaryDirectory() as tmp, EmulatedRig(backend, tmp, speedup=speedup) as rig:
        odometry = load_odometry(calibration_file(gait, repeats, seed, tmp)) if calibrated else None
        wm = WorldModel(params=WorldModelParams(ready_turns=ready_turns), odometry=odometry)
        env = make_robot_env(rig.url, task=task, perception=rig.camera_spec(), world_model=wm, watchdog_s=None)
        goal_steps, seen, pos_err, head_err, refused, kidnaps, not_started = [], 0, [], [], 0, 0, 0
        t0 = time.perf_counter()
        for k in range(episodes):
            policy = HandCodedPolicy()
            try:
                ts = env.reset(position=k) if task == "scoring_test" else env.reset()
            except PerceptionError:  # nothing to act on after the ready phase: the episode cannot start
                not_started += 1
                continue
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
    return {"robot": robot, "condition": condition, "episodes": episodes, "goals": len(goal_steps), "seen": seen,
            "not_started": not_started,
            "s_per_goal": float(np.mean(goal_steps)) * MACRO_ACTION_S if goal_steps else math.nan,
            "pos_median_cm": float(np.median(pos_err)), "pos_p90_cm": float(np.percentile(pos_err, 90)),
            "head_median_deg": float(np.median(head_err)), "head_p90_deg": float(np.percentile(head_err, 90)),
            "refused": refused, "kidnaps": kidnaps, "wall_s": wall}


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", default="fast,slow", help=f"some of {list(ROBOTS)} (default fast,slow)")
    p.add_argument("--task", default="scoring_test", choices=("scoring_test", "training"))
    p.add_argument("--positions", type=int, default=10, help="scoring-test positions (1..10)")
    p.add_argument("--episodes", type=int, default=10, help="training situations (--task training)")
    p.add_argument("--conditions", default="model table,calibrated", help=f"some of {list(CONDITIONS)}")
    p.add_argument("--speedup", type=positive_number, default=40.0)
    p.add_argument("--seed", type=ENV_SEED, default=0)
    p.add_argument("--repeats", type=int, default=5, help="calibration samples per primitive (calibrate's default 5)")
    a = p.parse_args(argv)
    robots, conditions = a.robots.split(","), a.conditions.split(",")
    n = a.positions if a.task == "scoring_test" else a.episodes
    if (any(r not in ROBOTS for r in robots) or any(c not in CONDITIONS for c in conditions) or not 1 <= a.positions <= 10
            or n < 1 or a.repeats < 2):
        print(f"bench_hw_odometry: --robots must be some of {list(ROBOTS)}, --conditions some of {list(CONDITIONS)}, "
              f"--positions 1..10, --episodes >= 1, --repeats >= 2; got {a.robots!r}, {a.conditions!r}, "
              f"{a.positions}, {a.episodes}, {a.repeats}", file=sys.stderr)
        return 2
    what = f"{n} scoring positions" if a.task == "scoring_test" else f"{n} training situations"
    print(f"bench_hw_odometry: {time.strftime('%Y-%m-%d')}, seed {a.seed}, {what}, "
          f"calibration of {a.repeats} samples per primitive")
    for robot in robots:
        res = {c: run(robot, c, n, a.speedup, a.seed, a.repeats, a.task) for c in conditions}
        for r in res.values():
            started = f"  started {n - r['not_started']}/{n}" if a.task == "training" else ""
            print(f"{robot:8s} {r['condition']:20s} goals {r['goals']}/{r['episodes']} (seen {r['seen']})  "
                  f"{r['s_per_goal']:.1f} s/goal  position error median {r['pos_median_cm']:.1f} cm p90 "
                  f"{r['pos_p90_cm']:.1f} cm  heading median {r['head_median_deg']:.1f} p90 {r['head_p90_deg']:.1f} deg"
                  f"  refused {r['refused']} kidnaps {r['kidnaps']}  wall {r['wall_s']:.0f} s{started}", flush=True)
        base = res[conditions[0]]
        for c in conditions[1:]:
            r = res[c]
            print(f"{robot:8s} {c} / {conditions[0]}: goals {r['goals']}/{base['goals']}, s/goal "
                  f"{r['s_per_goal'] / base['s_per_goal']:.3f}, position error median "
                  f"{r['pos_median_cm'] / base['pos_median_cm']:.3f}, p90 {r['pos_p90_cm'] / base['pos_p90_cm']:.3f}",
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
