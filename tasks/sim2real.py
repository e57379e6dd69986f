"""Re-tune the simulated gait to a real robot's measured primitive displacements (the sim-to-real loop).

    imitq hardware calibrate --robot URL --out logs/calib.json    # measure the real robot (operator enters values,
        [--tracker 'overhead:0?calib=field.json']                  # or the overhead camera measures them)
    python -m tasks.sim2real logs/calib.json --out logs/gait.json # fit GaitParams so the simulation matches
    tasks.load("training", gait_params=GaitParams.from_json("logs/gait.json"))
    imitq teach --out logs/teacher-gait --gait logs/gait.json   # the learner's commands take it as --gait FILE

Each primitive's main displacement is set by one `GaitParams` field (walk_forward Δx by `stride_forward`,
walk_backward Δx by `stride_backward`, both turns' |Δyaw| by `turn`). Displacement grows monotonically with its field,
so a few secant steps on the simulated mean (`tasks.calibrate.measure_primitives`) match the measured one.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from robosapien_io import atomic
from robosapien_io.args import ENV_SEED, Parser, int_at_least, run_script
from tasks.actions import ACTION_DURATION, PAUSE_DURATION
from tasks.calibrate import TO_CALIBRATION_UNITS, measure_primitives
from tasks.gait import GaitParams
from tasks.soccer import WALK_PER_ACTION_MAX

# A fit that ends farther than this from a target is not written: the robot is outside what the gait model reaches in
# the iterations given (each step changes a field at most 4x).
MISS_MAX = 0.05

# field -> (primitive(s), component index in measure_primitives' [dx, dy, dyaw], calibration key)
_KNOBS = {
    "stride_forward": (("walk_forward",), 0, "dx"),
    "stride_backward": (("walk_backward",), 0, "dx"),
    "turn": (("turn_right", "turn_left"), 2, "dyaw"),
}


def _target(calibration: dict[str, dict[str, float]], actions: tuple[str, ...], key: str) -> float | None:
    values = [abs(float(calibration[a][key])) for a in actions if a in calibration and key in calibration[a]]
    return float(np.mean(values)) if values else None


def _simulated(params: GaitParams, n: int, seed: int) -> dict[str, float]:
    prims = measure_primitives(n, seed, params=params)["primitives"]
    return {f: float(np.mean([abs(prims[a]["mean"][c]) * TO_CALIBRATION_UNITS[c] for a in acts]))
            for f, (acts, c, _) in _KNOBS.items()}


def tune_gait(calibration: dict[str, dict[str, float]], params: GaitParams | None = None, *, iterations: int = 3,
              n: int = 10, seed: int = 0, tolerance: float = 0.03) -> tuple[GaitParams, dict[str, dict[str, float]]]:
    """Fit the three displacement fields of `params` to `calibration` ({action: {"dx": m, "dy": m, "dyaw": deg}}).

    Returns the tuned parameters and, per field, the target, the simulated value before and after.
    """
    params = params or GaitParams()
    targets = {f: _target(calibration, acts, key) for f, (acts, _, key) in _KNOBS.items()}
    targets = {f: t for f, t in targets.items() if t is not None}
    if not targets:
        raise ValueError("calibration holds no dx for walk_forward / walk_backward nor dyaw for the turns")
    sim = _simulated(params, n, seed)
    report = {f: {"target": t, "before": sim[f]} for f, t in targets.items()}
    previous: dict[str, tuple[float, float]] = {}
    for _ in range(iterations):
        if all(abs(sim[f] / t - 1) < tolerance for f, t in targets.items() if t > 0):
            break
        updates = {}
        for f, t in targets.items():
            x, y = getattr(params, f), sim[f]
            if f in previous and previous[f][1] != y:  # secant step
                x0, y0 = previous[f]
                new = x + (t - y) * (x - x0) / (y - y0)
            else:  # first step: displacement roughly proportional to amplitude
                new = x * t / y if y > 1e-9 else x * 1.5
            previous[f] = (x, y)
            updates[f] = float(np.clip(new, 0.25 * x, 4.0 * x))
        params = dataclasses.replace(params, **updates)
        sim = _simulated(params, n, seed)
    for f in targets:
        report[f]["after"] = sim[f]
    return params, report


def _check_timing(doc: dict, path: Path) -> None:
    """The calibration's primitives must be timed as the simulation's (3.2 s held, 0.4 s pause): others are other
    primitives, which no gait fitted to the simulation's timing reproduces."""
    for key, sim in (("hold_s", ACTION_DURATION), ("pause_s", PAUSE_DURATION)):
        if key in doc and abs(doc[key] - sim) > 1e-9:
            raise ValueError(f"{path}: {key}: the primitives were timed {doc[key]!r} s, the simulation's macro action "
                             f"{sim:g} s; measure them again with the executor's default timing")


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m tasks.sim2real",
                    description="Fit the gait to a real robot's calibration JSON.")
    parser.add_argument("calibration", type=Path, help="JSON written by `imitq hardware calibrate`")
    parser.add_argument("--out", type=Path, required=True, help="where to write the tuned GaitParams JSON")
    # At least one of each: no iteration would write the untuned gait as if it were fitted, and no repetition has no mean.
    parser.add_argument("--iterations", type=int_at_least(1), default=3, help="secant steps at most (default 3)")
    parser.add_argument("--n", type=int_at_least(1), default=10,
                        help="simulated repetitions per primitive and iteration (default 10)")
    parser.add_argument("--seed", type=ENV_SEED, default=0, help="seed of the simulated repetitions (default 0)")
    args = parser.parse_args(argv)
    from tasks.hardware.calibrate import CalibrationError, read_calibration, validate_calibration

    try:
        atomic.check_writable_file(args.out, choose="choose another --out")  # before the fit's simulations
    except atomic.OutputPathError as err:
        parser.exit(2, f"error: --out {err}\n")
    try:
        doc = read_calibration(args.calibration)  # read once: its means and its timing
        calibration = validate_calibration(doc, str(args.calibration))
        _check_timing(doc, args.calibration)
        params, report = tune_gait(calibration, iterations=args.iterations, n=args.n, seed=args.seed)
    except (CalibrationError, ValueError) as err:
        parser.exit(2, f"error: {err}\n")
    for f, r in report.items():
        unit = "deg" if f == "turn" else "m"
        print(f"{f:16s} target {r['target']:.3f} {unit}: simulated {r['before']:.3f} -> {r['after']:.3f}")
    missed = [f for f, r in report.items() if r["target"] > 0 and abs(r["after"] / r["target"] - 1) > MISS_MAX]
    if missed:
        parser.exit(1, f"error: the fit missed {', '.join(missed)} by more than {MISS_MAX:.0%} after {args.iterations} "
                       "iteration(s); nothing written (more --iterations, or a robot this gait model cannot match)\n")
    if report.get("stride_forward", {}).get("after", 0.0) > WALK_PER_ACTION_MAX:
        parser.exit(1, f"error: the fitted walk_forward moves {report['stride_forward']['after']:.3f} m an action, more "
                       f"than the {WALK_PER_ACTION_MAX:g} m the tasks allow for (tasks.soccer.WALK_PER_ACTION_MAX); "
                       "nothing written\n")
    atomic.write_json(args.out, dataclasses.asdict(params), sort_keys=False)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_script(main))
