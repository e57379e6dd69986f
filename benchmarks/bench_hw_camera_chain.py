"""A policy's scoring test through the emulator: the overhead-camera chain against ground truth.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_hw_camera_chain.py [--positions 10] [--speedup 40] [--seed 0]
        [--variation NAME|FILE|JSON] [--policy RUN_DIR | policy.json]
        [--overhead-size 1600x1200] [--marker-size 0.08] [--blur SIGMA]

The policy is the hand-coded behaviour, or a learned one (`--policy`: a run folder or policy file of imitq).

Both runs use the emulator on a pty with the same seed. Baseline: the emulator serves its ground-truth pose and ball
(`PERCEIVE`). Chain: the emulator serves its overhead view as MJPEG, the field is calibrated from that stream's corner
markers, and the robot environment measures with the overhead tracker only (no PERCEIVE, no typing). Printed per run:
goals, mean robot seconds per goal, the tracker's position error against the simulation after each action (median and
95th percentile), wall time; and the ratios chain / baseline.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from robosapien_io.args import ENV_SEED, Parser, int_at_least, positive_number  # noqa: E402
from tasks.hardware.cli import robot_marker_size  # noqa: E402
from tasks.soccer import SCORING_BALL_ANGLES_DEG  # noqa: E402

POSITIONS = len(SCORING_BALL_ANGLES_DEG)  # the scoring test's


def _policy(path: str | None):
    if path is None:
        from tasks.behaviors import HandCodedPolicy

        return HandCodedPolicy()
    from imitq.policy import load_policy

    return load_policy(path).act


def run(positions: int, speedup: float, seed: int, variation: Any, cameras: bool,
        policy_path: str | None = None, overhead_size: tuple[int, int] = (1600, 1200), marker_m: float = 0.08,
        blur_px: float = 0.0) -> dict:
    from tasks.hardware import make_robot_env
    from tasks.hardware.emulator import DmControlBackend
    from tasks.hardware.errors import PerceptionError
    from tasks.hardware.executor import MACRO_ACTION_S
    from tasks.hardware.rig import EmulatedRig
    from tasks.hardware.sim_cameras import SimCameras

    kw = {"variation": variation} if variation is not None else {}
    cams = (SimCameras(views=("overhead",), overhead_size=overhead_size, marker_size_m=marker_m,
                       overhead_blur_px=blur_px) if cameras else None)
    backend = DmControlBackend(seed=seed, cameras=cams, **kw)
    with tempfile.TemporaryDirectory() as tmp, EmulatedRig(backend, tmp, speedup=speedup) as rig:
        tracker = rig.tracker_spec() if cameras else None
        env = make_robot_env(rig.url, task="scoring_test", tracker=tracker)
        policy = _policy(policy_path)
        outcomes, steps, errors = [], [], []
        t0 = time.perf_counter()
        for k in range(positions):
            try:
                ts = env.reset(position=k)
                while not ts.last():
                    ts = env.step(policy(ts.observation["state"]))
                    truth = backend.physics.robot_pose()
                    errors.append(math.dist(truth[:2], env._est["robot"][0][:2]))
                outcomes.append(env.outcome)
            except PerceptionError:  # the marker not found: on a robot, the operator is called; here, no goal
                outcomes.append("lost")
            steps.append(env.steps)
        wall = time.perf_counter() - t0
        env.close()
    goals = [s for o, s in zip(outcomes, steps, strict=True) if o == "success"]
    return {"goals": len(goals), "episodes": positions, "outcomes": outcomes,
            "s_per_goal": float(np.mean(goals)) * MACRO_ACTION_S if goals else math.nan,
            "err_median_m": float(np.median(errors)) if errors else math.nan,
            "err_p95_m": float(np.percentile(errors, 95)) if errors else math.nan, "wall_s": wall,
            "perceive_requests": sum(line.startswith("PERCEIVE") for line in rig.emulator.received)}


def positions_arg(text: str) -> int:
    """`--positions`: how many of the scoring test's positions, from the first (1 to POSITIONS)."""
    value = int_at_least(1)(text)
    if value > POSITIONS:
        raise argparse.ArgumentTypeError(f"expected a whole number in [1, {POSITIONS}], got {text!r}")
    return value


def overhead_size_arg(text: str) -> tuple[int, int]:
    """`--overhead-size WxH`: a frame of at least one pixel each way."""
    w, _, h = text.partition("x")
    if not (w.isdigit() and h.isdigit()) or int(w) < 1 or int(h) < 1:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, each at least 1, got {text!r}")
    return int(w), int(h)


def main(argv: list[str] | None = None) -> None:
    p = Parser(description=__doc__.split("\n\n")[0])
    p.add_argument("--positions", type=positions_arg, default=POSITIONS, help=f"scoring-test positions (1..{POSITIONS})")
    p.add_argument("--speedup", type=positive_number, default=40.0)
    p.add_argument("--seed", type=ENV_SEED, default=0)
    p.add_argument("--variation", default=None, metavar="NAME|FILE|JSON",
                   help="the emulator's physics spreads, as `python -m tasks.hardware emulator --variation` takes them")
    p.add_argument("--policy", default=None, help="imitq run folder or policy file (default: the hand-coded one)")
    p.add_argument("--overhead-size", type=overhead_size_arg, default="1600x1200", metavar="WxH",
                   help="the overhead camera's frame size")
    p.add_argument("--marker-size", type=robot_marker_size, default=0.08, metavar="M", help="the head marker's edge (m)")
    p.add_argument("--blur", type=float, default=0.0, metavar="SIGMA",
                   help="the overhead frame blurred by a Gaussian of SIGMA pixels (a soft webcam lens)")
    a = p.parse_args(argv)
    if not 0 <= a.blur < 10:
        p.exit(2, f"bench_hw_camera_chain: --blur must be 0-10 px, got {a.blur}\n")
    size = a.overhead_size
    if a.variation is not None:  # a misspelled preset or bad JSON is one line here, before any emulator starts
        from tasks.hardware.cli import variation_arg

        try:
            a.variation = variation_arg(a.variation)
        except ValueError as e:
            p.exit(2, f"bench_hw_camera_chain: {e}\n")
    if a.policy is not None:  # a bad path is one line here, before any emulator or link starts
        from imitq.policy import PolicyFileError

        try:
            _policy(a.policy)
        except PolicyFileError as exc:
            p.error(f"--policy: {exc}")
    base = run(a.positions, a.speedup, a.seed, a.variation, cameras=False, policy_path=a.policy)
    chain = run(a.positions, a.speedup, a.seed, a.variation, cameras=True, policy_path=a.policy, overhead_size=size,
                marker_m=a.marker_size, blur_px=a.blur)
    print(f"overhead camera {size[0]}x{size[1]}, head marker {100 * a.marker_size:g} cm"
          + (f", blur sigma {a.blur:g} px" if a.blur else ""))
    for name, r in (("ground truth", base), ("camera chain", chain)):
        print(f"{name:13s} goals {r['goals']}/{r['episodes']}  {r['s_per_goal']:.1f} s/goal  position error median "
              f"{r['err_median_m'] * 100:.1f} cm p95 {r['err_p95_m'] * 100:.1f} cm  wall {r['wall_s']:.0f} s  "
              f"PERCEIVE requests {r['perceive_requests']}  {r['outcomes']}")
    # No goal in the baseline: a ratio of goals is undefined (not the 1.00 that dividing by max(goals, 1) gave).
    goals = f"{chain['goals'] / base['goals']:.2f}" if base["goals"] else f"n/a ({chain['goals']} against 0)"
    print(f"ratio chain/ground truth: goals {goals}  s/goal "
          f"{chain['s_per_goal'] / base['s_per_goal']:.2f}  wall {chain['wall_s'] / base['wall_s']:.2f}")


if __name__ == "__main__":
    main()
