"""The transfer table: how each controller fares under each sensing mode and each realistic gap.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_transfer.py [--policy NAME=PATH ...] [--situations 50]
        [--columns ground_truth,camera,friction,...,camera+realistic] [--seed 0]

Rows: the hand-coded behaviour, and every policy file given with `--policy NAME=PATH` (written by `imitq train`; for
example one trained on ground truth and one trained with `--perception camera --variation realistic`). Columns:
ground truth, camera, each variation preset of `tasks.variation.PRESETS` (ground-truth sensing), camera plus the
`realistic` preset, and camera with the start pose unknown (`start_pose="unknown"`: a ready phase turns the robot until
it is localised, as on the robot). Each cell: the scoring test's successes out of 10 and mean successful duration,
then the success rate over `--situations` training situations (the same situations, from `--seed`, for every row and
column). Several `--policy` with one NAME (the seeds of one training condition) print a row each, then their sum: the
README's five-seed table is

    bench_transfer.py --policy "camera=logs/cam/iv_s100" ... --policy "camera=logs/cam/iv_s104" --situations 10
        --columns ground_truth,camera,camera+realistic,camera+unknown_start
The baseline of every ratio is the row's ground-truth column, printed in the same run.
"""

from __future__ import annotations

import math
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import tasks  # noqa: E402
from robosapien_io.args import ENV_SEED, Parser  # noqa: E402
from tasks.behaviors import HandCodedPolicy  # noqa: E402
from tasks.variation import PRESETS  # noqa: E402

SENSING = {"ground_truth": {}, "camera": {"perception": "camera"}}


def columns() -> dict[str, dict]:
    """Every column's task keyword arguments, derived from the presets."""
    out = dict(SENSING)
    for name in PRESETS:
        if name != "nominal":
            out[name] = {"variation": name}
    out["camera+realistic"] = {"perception": "camera", "variation": "realistic"}
    out["camera+unknown_start"] = {"perception": "camera", "start_pose": "unknown"}  # the ready phase first
    return out


def play(env, policy) -> tuple[str, float]:
    ts = env.reset()
    if hasattr(policy, "reset"):
        policy.reset()
    while not ts.last():
        ts = env.step(policy(ts.observation["state"]))
    return env.task.outcome, float(env.physics.data.time)


def cell(policy, kwargs: dict, situations: int, seed: int) -> dict:
    scoring = tasks.load("scoring_test", seed=seed, **kwargs)
    results = [play(scoring, policy) for _ in range(10)]
    training = tasks.load("training", seed=seed, **kwargs)
    train_ok = sum(play(training, policy)[0] == "success" for _ in range(situations))
    return {"episodes": len(results), "durations": [t for o, t in results if o == "success"],
            "training_ok": train_ok, "situations": situations}


def combine(cells: list[dict]) -> dict:
    """The sum of several cells (one condition's policies): successes and situations add, durations pool."""
    return {"episodes": sum(c["episodes"] for c in cells), "durations": [t for c in cells for t in c["durations"]],
            "training_ok": sum(c["training_ok"] for c in cells), "situations": sum(c["situations"] for c in cells)}


def figures(c: dict) -> dict:
    """A cell's scoring successes, mean successful duration (s) and training success rate."""
    return {"scoring": len(c["durations"]), "duration": float(np.mean(c["durations"])) if c["durations"] else math.nan,
            "training": c["training_ok"] / c["situations"] if c["situations"] else math.nan}


def cell_text(c: dict) -> str:
    """A cell as the tables print it, e.g. "9/10, 117 s; 64 %"; a figure with nothing to average (no goal, no
    situation) is "-"."""
    f = figures(c)
    duration = f"{f['duration']:.0f} s" if math.isfinite(f["duration"]) else "-"
    training = f"{100 * f['training']:.0f} %" if math.isfinite(f["training"]) else "-"
    return f"{f['scoring']}/{c['episodes']}, {duration}; {training}"


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", action="append", default=[], metavar="NAME=PATH", help="a policy file (repeatable)")
    ap.add_argument("--situations", type=int, default=50, help="training situations per cell")
    ap.add_argument("--columns", default=None, help=f"comma-separated, default all: {','.join(columns())}")
    ap.add_argument("--seed", type=ENV_SEED, default=0)
    args = ap.parse_args(argv)
    cols = columns()
    chosen = list(cols) if args.columns is None else args.columns.split(",")
    unknown = [c for c in chosen if c not in cols]
    if unknown or "ground_truth" not in chosen or args.situations < 0:
        print(f"bench_transfer: --columns must include ground_truth and be some of {list(cols)}, and --situations "
              f">= 0; got {args.columns!r}, {args.situations}", file=sys.stderr)
        return 2
    rows: dict[str, list] = {"hand-coded": [HandCodedPolicy()]}
    for spec in args.policy:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            print(f"bench_transfer: --policy expects NAME=PATH, got {spec!r}", file=sys.stderr)
            return 2
        from imitq.policy import PolicyFileError, load_policy

        try:
            rows.setdefault(name, []).append(load_policy(path))
        except PolicyFileError as e:
            print(f"bench_transfer: --policy {name}: {e}", file=sys.stderr)
            return 2
    print(f"transfer table: scoring test successes, mean successful duration (s); success over "
          f"{args.situations} training situations; seed {args.seed}")
    print("| controller | " + " | ".join(chosen) + " |")
    print("|---|" + "---|" * len(chosen))
    ratios: dict[str, list[str]] = {}
    for name, policies in rows.items():
        per_policy = []
        for k, policy in enumerate(policies):
            cells = [cell(policy, cols[c], args.situations, args.seed) for c in chosen]
            per_policy.append(cells)
            label = name if len(policies) == 1 else f"{name} #{k + 1}"
            print(f"| {label} | " + " | ".join(cell_text(c) for c in cells) + " |", flush=True)
        cells = [combine(list(column)) for column in zip(*per_policy, strict=True)]
        if len(policies) > 1:
            print(f"| **{name}, {len(policies)} policies** | " + " | ".join(cell_text(c) for c in cells) + " |", flush=True)
        figs = [figures(c) for c in cells]
        gt = figs[chosen.index("ground_truth")]
        ratios[name] = [f"{_ratio(r['scoring'], gt['scoring'])}, {_ratio(r['duration'], gt['duration'])}; "
                        f"{_ratio(r['training'], gt['training'])}" for r in figs]
    print("\nratios to the row's ground-truth column (the same run): scoring successes, mean successful duration; "
          "training success")
    print("| controller | " + " | ".join(chosen) + " |")
    print("|---|" + "---|" * len(chosen))
    for name, text in ratios.items():
        print(f"| {name} | " + " | ".join(text) + " |")
    return 0


def _ratio(value: float, baseline: float) -> str:
    return f"{value / baseline:.2f}" if baseline and math.isfinite(value) and math.isfinite(baseline) else "-"


if __name__ == "__main__":
    sys.exit(main())
