"""Run a grid of learner variants over seeds on the simulation, one run at a time, and print what each scored.

    python experiments/sweep.py --teacher-data logs/teacher --out logs/sweep --setup iv --trials 30 --seeds 0-9 \\
        --variant paper --variant res12:features.resolution_1d=12,features.resolution_2d=12,features.resolution_3d=8

A variant is NAME or NAME:FIELD=VALUE,FIELD=VALUE with AgentConfig fields (features.FIELD for FeatureConfig ones,
as `imitq.config.with_overrides` takes them; each VALUE is parsed as its flag would be, `imitq.flags.parse_option`);
`paper` is the preset with no change. Finished runs are skipped, so the command continues where it stopped. The
table gives, per variant over all seeds: scoring successes in trials 1-20 and 21-end, the first scoring goal per
seed, the success rate at the last trial (the paper's window of 50) and the mean successful duration.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import re
import sys
from pathlib import Path

from imitq.flags import Parser
from robosapien_io.args import SEED_MAX, int_at_least


def parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            seeds = range(int(lo), int(hi or lo) + 1)
            if not seeds:  # a reversed range: it would run nothing and print an empty row
                raise ValueError
            if seeds.start < 0 or seeds.stop - 1 > SEED_MAX:  # the runs' seeds (a range to 2**32 would be built whole)
                raise ValueError
            out.extend(seeds)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seeds in [0, {SEED_MAX}] like 0-4 or 0,2,5 (a range low-high), "
                                         f"got {text!r}") from None
    return out


def variant_config(setup: str, gamma: float, spec_text: str):
    from imitq.config import AgentConfig, setup_config, with_overrides
    from imitq.flags import parse_option

    name, _, assigns = spec_text.partition(":")
    # A folder's name: no '/', and not '.' or '..' (--variant ../../x had written outside --out).
    if not re.fullmatch(r"[\w.+-]+", name) or not name.strip("."):
        raise ValueError(f"bad variant {spec_text!r} (a name of letters, digits and _ . + -)")
    over = dict(item.partition("=")[::2] for item in filter(None, assigns.split(",")))
    fixed = sorted(set(over) & {"setup", "gamma"})
    if fixed:  # the sweep's own --setup and --gamma name its folders and its table
        raise ValueError(f"variant {name!r} sets {', '.join(fixed)}: give --setup / --gamma (a sweep of its own)")
    return name, with_overrides(setup_config(setup, gamma=gamma),
                                {k: parse_option(AgentConfig, k, v) for k, v in over.items()})


def summarise(run_dir: Path) -> dict:
    with open(run_dir / "metrics.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["kind"] == "scoring"]
    goals = [r["outcome"] == "success" for r in rows]
    first = next((int(r["trial"]) + 1 for r in rows if r["outcome"] == "success"), None)
    return {"n": len(rows), "early": sum(goals[:20]), "late": sum(goals[20:]), "late_n": max(0, len(goals) - 20),
            "first": first, "final_rate": float(rows[-1]["success_rate"]) if rows else 0.0,
            "duration": float(rows[-1]["mean_success_duration_s"]) if rows else float("nan")}


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__.split("\n\n")[0])
    p.add_argument("--teacher-data", required=True)
    p.add_argument("--out", required=True)
    from imitq.config import SETUPS, AgentConfig  # no numba: the parser stays quick to build

    p.add_argument("--setup", default="iv", choices=tuple(SETUPS))
    from imitq.flags import option_type

    p.add_argument("--gamma", type=option_type(AgentConfig, "gamma"), default=0.98)
    p.add_argument("--trials", type=int_at_least(1), default=30)
    p.add_argument("--seeds", default="0-4", type=parse_seeds)
    p.add_argument("--variant", action="append", default=[])
    a = p.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    from imitq.cli_world import soccer_state_spec
    from imitq.dataset import TeacherDataError, load_teacher_episodes
    from imitq.experiment import ExperimentConfig, run_job, strict_json
    from imitq.words import count

    spec = soccer_state_spec()
    out = Path(a.out)
    teacher = str(Path(a.teacher_data).resolve())
    table = []
    try:  # every variant is built before the first run, so a typo costs no run
        variants = [variant_config(a.setup, a.gamma, text) for text in a.variant or ["paper"]]
        names = [name for name, _ in variants]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:  # each is a folder: the second would run into the first's
            raise ValueError(f"variant name(s) {', '.join(twice)} given twice")
    except (TypeError, ValueError) as exc:
        p.error(f"--variant: {exc} (expected NAME or NAME:FIELD=VALUE,...)")
    # a file where the output folder goes (a typo'd --out) fails here, not as a traceback of the first run
    in_the_way = next((d for d in (out, *out.absolute().parents) if d.exists()), None)
    if in_the_way is not None and not in_the_way.is_dir():
        p.error(f"--out {out}: a file is in the way of this folder ({in_the_way})")
    try:  # then read the dataset once, as `imitq reproduce` does, so a bad dataset fails before any run
        load_teacher_episodes(teacher, state_dim=spec.dim, n_actions=4)
    except TeacherDataError as exc:
        p.error(f"--teacher-data: {exc}")
    for name, agent in variants:
        per_seed = []
        for seed in a.seeds:
            cfg = ExperimentConfig(agent=agent, trials=a.trials, seed=seed, teacher_data=teacher, label=name)
            run_dir = out / f"{a.setup}_g{a.gamma:g}_{name}" / f"seed{seed}"
            try:  # e.g. fewer --trials than the run folder already holds: said in one line, the folder kept
                res = run_job({"config": cfg.to_json(), "run_dir": str(run_dir), "spec": spec.to_json()})
            except (FileExistsError, ValueError) as exc:
                p.error(str(exc))
            s = summarise(run_dir)
            s["seed"], s["wall_s"] = seed, res.get("timing", {}).get("total_s", float("nan"))
            per_seed.append(s)
            print(strict_json({"variant": name, **s}), flush=True)
        table.append(table_row(name, per_seed))
    print(f"\nsetup {a.setup}, gamma {a.gamma:g}, {count(a.trials, 'trial')}, seeds {', '.join(map(str, a.seeds))}")
    print("| variant | scoring successes, trials 1-20 | trials 21-end | first goal per seed | success rate at the end "
          "| mean successful duration (s), over the seeds that scored |")
    print("|---|---|---|---|---|---|")
    for row in table:
        print(row)
    return 0


def table_row(name: str, per_seed: list[dict]) -> str:
    """One variant's row from its seeds' `summarise` dicts; "-" where a seed has no goal (a first goal, a duration)."""
    early, n_early = sum(s["early"] for s in per_seed), sum(min(20, s["n"]) for s in per_seed)
    late, n_late = sum(s["late"] for s in per_seed), sum(s["late_n"] for s in per_seed)
    first = ", ".join("-" if s["first"] is None else str(s["first"]) for s in per_seed)
    rate = ", ".join(f"{s['final_rate']:.2f}" for s in per_seed)
    # A seed without a goal has no duration; averaging it in would make the whole column nan.
    scored = [s["duration"] for s in per_seed if math.isfinite(s["duration"])]
    dur = f"{sum(scored) / len(scored):.1f} ({len(scored)} of {len(per_seed)})" if scored else "-"
    return f"| {name} | {early} of {n_early} | {late} of {n_late} | {first} | {rate} | {dur} |"


if __name__ == "__main__":
    sys.exit(main())
