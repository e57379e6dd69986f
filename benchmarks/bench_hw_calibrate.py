"""The primitive calibration measured by the overhead camera, against the emulated robot's true displacements.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_hw_calibrate.py [--repeats 5] [--seeds 0,1,2]
        [--variation NAME|FILE|JSON] [--speedup 40] [--marker-size 0.08]

For each seed: the emulator on a pty (the robot simulated, `--variation` drawn once with that seed: one robot), its
overhead view served as MJPEG, the field calibrated from that stream's markers, then `python -m tasks.hardware
calibrate --tracker ...` with nothing typed. The baseline is the simulation's own record of the same actions: the
trunk's pose before and after each (what a perfect tape measure would give). Printed per primitive: the true mean
displacement, the tracked mean, their difference and the primitives' own spread; then, for `tasks.sim2real`'s gait fit,
the fields fitted to the tracked calibration against those fitted to the true one (their ratio), and the wall time of
a tracked sample.
"""

from __future__ import annotations

import io
import math
import os
import tempfile
import time
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from robosapien_io.args import ENV_SEED, Parser, comma_separated, int_at_least, positive_number  # noqa: E402
from tasks.hardware.cli import robot_marker_size, variation_arg  # noqa: E402

KEYS = ("dx", "dy", "dyaw")


def calibrate_once(seed: int, repeats: int, speedup: float, variation: Any, marker_m: float = 0.08) -> dict[str, Any]:
    """One tracked calibration through the emulator: the measured document, the true displacements, seconds a sample."""
    import json

    from tasks.hardware.calibrate import displacement
    from tasks.hardware.cli import main as hw_main
    from tasks.hardware.emulator import DmControlBackend
    from tasks.hardware.executor import ACTIONS
    from tasks.hardware.rig import EmulatedRig
    from tasks.hardware.sim_cameras import SimCameras

    class Recording(DmControlBackend):
        def __init__(self, *a: Any, **kw: Any) -> None:
            super().__init__(*a, **kw)
            self.moves: list[tuple[str, dict[str, float]]] = []

        def step(self, action: int) -> None:
            before = self.physics.robot_pose()
            super().step(action)
            self.moves.append((ACTIONS[action], displacement(before, self.physics.robot_pose())))

    cams = SimCameras(views=("overhead",), marker_size_m=marker_m)  # the plate set back for its size
    backend = Recording(seed=seed, cameras=cams,
                        **({"variation": variation} if variation is not None else {}))
    with tempfile.TemporaryDirectory() as tmp, EmulatedRig(backend, tmp, speedup=speedup) as rig:
        spec = rig.tracker_spec()
        out = os.path.join(tmp, "calib.json")
        t0 = time.perf_counter()
        status = hw_main(["calibrate", "--robot", rig.url, "--out", out, "--repeats", str(repeats),
                          "--tracker", spec], stdin=io.StringIO(""), stdout=io.StringIO())
        wall = time.perf_counter() - t0
        if status != 0:
            raise SystemExit(f"bench_hw_calibrate: the tracked calibration exited {status}")
        with open(out) as f:
            doc = json.load(f)
    truth: dict[str, list[dict[str, float]]] = {a: [] for a in ACTIONS}
    for action, d in backend.moves:
        truth[action].append(d)
    return {"doc": doc, "truth": truth, "s_per_sample": wall / (repeats * len(ACTIONS))}


def _means(rows: dict[str, list[dict[str, float]]]) -> dict[str, dict[str, float]]:
    return {a: {k: float(np.mean([r[k] for r in rs])) for k in KEYS} for a, rs in rows.items()}


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int_at_least(2), default=5,
                   help="repetitions per primitive (default 5, the CLI's; 2 at least, for a spread)")
    p.add_argument("--seeds", type=comma_separated(ENV_SEED), default="0,1,2",
                   help="comma-separated emulator seeds (one robot each)")
    p.add_argument("--variation", default="actuators", metavar="NAME|FILE|JSON",
                   help="the emulated robot's physics spreads, drawn once per seed (default actuators: +-20 %% gains)")
    p.add_argument("--speedup", type=positive_number, default=40.0)
    p.add_argument("--marker-size", type=robot_marker_size, default=0.08, metavar="M",
                   help="the head marker's edge (m; default 0.08, 22 px in the emulator's view)")
    a = p.parse_args(argv)
    from tasks.sim2real import tune_gait

    seeds = a.seeds
    try:
        variation = variation_arg(a.variation)
    except ValueError as e:
        p.exit(2, f"bench_hw_calibrate: {e}\n")
    errors: dict[str, list[float]] = {k: [] for k in KEYS}
    ratios: dict[str, list[float]] = {}
    for seed in seeds:
        r = calibrate_once(seed, a.repeats, a.speedup, variation, a.marker_size)
        measured = {act: e["mean"] for act, e in r["doc"]["primitives"].items()}
        true = _means(r["truth"])
        print(f"seed {seed} ({a.variation}), {a.repeats} repetitions, {r['s_per_sample']:.2f} s of wall time a sample:")
        for act in measured:
            spread = {k: float(np.std([t[k] for t in r["truth"][act]], ddof=1)) if a.repeats > 1 else math.nan
                      for k in KEYS}
            diff = {k: measured[act][k] - true[act][k] for k in KEYS}
            for k in KEYS:
                errors[k].append(abs(diff[k]))
            print(f"  {act:14s} true dx {true[act]['dx']:+.3f} dy {true[act]['dy']:+.3f} m dyaw "
                  f"{true[act]['dyaw']:+6.1f} deg | tracked - true: {diff['dx'] * 100:+.2f} {diff['dy'] * 100:+.2f} cm "
                  f"{diff['dyaw']:+.2f} deg | the primitive's own sd {spread['dx'] * 100:.2f} {spread['dy'] * 100:.2f} "
                  f"cm {spread['dyaw']:.2f} deg")
        fitted_tracked, _ = tune_gait(measured)
        fitted_true, _ = tune_gait(true)
        for f in ("stride_forward", "stride_backward", "turn"):
            ratio = getattr(fitted_tracked, f) / getattr(fitted_true, f)
            ratios.setdefault(f, []).append(ratio)
            print(f"  sim2real {f}: fitted to the tracked calibration {getattr(fitted_tracked, f):.4f}, to the true "
                  f"displacements {getattr(fitted_true, f):.4f} (ratio {ratio:.3f})")
    print(f"over {len(seeds)} seeds x 4 primitives, |tracked mean - true mean|: dx max {max(errors['dx']) * 100:.2f} cm, "
          f"dy max {max(errors['dy']) * 100:.2f} cm, dyaw max {max(errors['dyaw']):.2f} deg (median "
          f"{np.median(errors['dyaw']):.2f})")
    print("sim2real fields, tracked / true: " + ", ".join(f"{f} {min(v):.3f}-{max(v):.3f}" for f, v in ratios.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
