"""The README's results table from run folders: one row per (setup, gamma), the paper's figures per seed.

    python experiments/table.py logs/fig2/runs/*

Columns: seeds and trials; scoring successes in trials 1-20 (all seeds, and per seed); in trials 100-200 (or 21 to
the end for shorter runs); the success rate that the paper plots (goals over the last 50 scoring episodes, the history
starting as 50 failures) at trials 50 and 70, mean over seeds and range: trial 50 is the first point of the paper's
curve that counts real episodes only, which is where Fig. 2 reads "about 90 % almost at once", and trial 70 is where
it reads "stable near 100 %"; the seeds at >= 0.9 at the last trial; the first scoring goal per seed; the mean
duration of the successful scoring episodes over all trials run and seeds. A run folder without a scoring episode
yet (a run of 0 trials) is left out, with a note on stderr.
"""

from __future__ import annotations

import sys
from collections import defaultdict
from pathlib import Path

from imitq.figures import FigureError, distinct_runs, load_run, one_window


def load(run_dir: Path) -> tuple[tuple[str, float], dict]:
    """One run's scoring episodes, through the figures' own reader (`imitq.figures.load_run`)."""
    r = load_run(run_dir)
    ok, rates = r["success"].tolist(), r["success_rate"].tolist()
    return (r["setup"], r["gamma"]), {
        "dir": r["dir"], "window": r["window"], "seed": r["seed"], "ok": ok, "rates": rates,
        "durations": r["episode_duration"][r["success"]].tolist(),
        "final_rate": rates[-1] if rates else 0.0,
        "first": next((k + 1 for k, v in enumerate(ok) if v), None)}


def rate_at(runs: list[dict], trial: int) -> str:
    """The plotted success rate at `trial` (1-based): mean over the seeds, and its range."""
    if min(len(r["rates"]) for r in runs) < trial:
        return "-"
    v = [r["rates"][trial - 1] for r in runs]
    return f"{sum(v) / len(v):.2f} ({min(v):.2f}-{max(v):.2f})"


def rows(run_dirs: list[Path]) -> list[str]:
    """The table's lines. A run folder without a scoring episode yet (0 trials run) is left out, as `imitq figures`
    leaves it out, and said so in one line on stderr; FigureError where none is left."""
    groups: dict[tuple[str, float], list[dict]] = defaultdict(list)
    empty = []
    for d in distinct_runs(run_dirs):  # a folder given twice is one seed
        if (d / "metrics.csv").is_file():
            key, run = load(d)
            if run["ok"]:
                groups[key].append(run)
            else:
                empty.append(d)
    if not groups:
        raise FigureError("the run folders hold no scoring episodes yet")
    one_window([r for runs in groups.values() for r in runs])
    for d in empty:
        print(f"table.py: note: {d}: no scoring episode yet; left out", file=sys.stderr)
    out = ["| setup | gamma | seeds x trials | scoring successes, trials 1-20 | trials 100-200 (or 21-end) | success "
           "rate at trial 50 | at trial 70 | seeds at >= 0.9 at the end | first goal per seed | mean successful "
           "duration (s) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for (setup, gamma), runs in sorted(groups.items()):
        runs.sort(key=lambda r: r["seed"])
        n = min(len(r["ok"]) for r in runs)
        lo = 99 if n >= 200 else 20
        early = [sum(r["ok"][:min(20, n)]) for r in runs]  # the trials every seed has, as n_early counts them
        late = [sum(r["ok"][lo:n]) for r in runs]
        n_early, n_late = len(runs) * min(20, n), len(runs) * max(0, n - lo)
        durs = [d for r in runs for d in r["durations"]]
        late_txt = f"{100 * sum(late) / n_late:.1f} % ({sum(late)} of {n_late}; trials {lo + 1}-{n})" if n_late else "-"
        dur_txt = f"{sum(durs) / len(durs):.1f}" if durs else "-"
        out.append(f"| {setup} | {gamma:g} | {len(runs)} x {n} | {100 * sum(early) / n_early:.0f} % "
                   f"({', '.join(map(str, early))} of {min(20, n)}) | {late_txt} | {rate_at(runs, 50)} | {rate_at(runs, 70)} | "
                   f"{sum(r['final_rate'] >= 0.9 for r in runs)} of {len(runs)} | "
                   f"{', '.join('-' if r['first'] is None else str(r['first']) for r in runs)} | "
                   f"{dur_txt} |")
    return out


def main(argv: list[str]) -> int:
    if argv and argv[0] in ("-h", "--help"):
        print(f"usage: python experiments/table.py RUN_DIR [RUN_DIR ...]\n\n{__doc__.strip()}")
        return 0
    paths = [Path(p) for p in argv]
    missing = [str(p) for p in paths if not p.exists()]
    if missing or not any((p / "metrics.csv").is_file() for p in paths):
        why = f"no such path: {missing[0]}" if missing else f"no run folder (one with metrics.csv) among {len(paths)} paths"
        print(f"table.py: error: {why}; usage: python experiments/table.py RUN_DIR [RUN_DIR ...]", file=sys.stderr)
        return 2
    try:
        table = rows(paths)
    except FigureError as exc:  # a damaged run folder: its file named, in one line
        print(f"table.py: error: {exc}", file=sys.stderr)
        return 2
    print("\n".join(table))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
