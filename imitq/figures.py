"""Figures (matplotlib, Agg) and the markdown report from run folders: Fig. 2 (setups) and Fig. 3 (discount).

Curves are per trial: the windowed success rate after the trial's scoring episode, and the mean duration of the last
50 successful scoring episodes. Across seeds we draw the mean and shade min..max.
"""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from imitq import atomic
from imitq.reproduce import FIG2_GAMMA
from imitq.words import count

PAPER = {
    "i": "little success within 200 trials",
    "ii": "about 70 % after few trials, then no further progress",
    "iii": "slower start, near 100 % after 200 trials",
    "iv": "about 90 % almost at once, stable near 100 % after 70 trials",
}
PAPER_FIG3 = "lower gamma -> shorter successful episodes (0.97 fastest, 1.0 slowest); success rate about equal"
PAPER_ROBOT = "learned policy 153 s vs hand-coded 173 s on the real robot (10/10 scoring episodes)"
# The figures make_figures draws: file name, then title
FIG2 = ("fig2_success_rate.png", "Fig. 2: imitation and memory")
FIG3 = ("fig3_duration.png", "Fig. 3: discount factor")
FIGURES = (FIG2, FIG3)


class FigureError(ValueError):
    pass


def load_run(run_dir: Path) -> dict:
    run_dir = Path(run_dir)
    cfg_p, met_p = run_dir / "config.json", run_dir / "metrics.csv"
    if not cfg_p.is_file() or not met_p.is_file():
        raise FigureError(f"{run_dir}: not a run folder (needs config.json and metrics.csv)")
    try:
        cfg = json.loads(cfg_p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FigureError(f"{cfg_p}: cannot read ({exc})") from exc
    setup, gamma, seed, window = _config_fields(cfg_p, cfg)
    try:
        with open(met_p, newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise FigureError(f"{met_p}: cannot read ({exc})") from exc
    try:
        scoring = [r for r in rows if r["kind"] == "scoring"]
        sr = np.array([float(r["success_rate"]) for r in scoring])
        dur = np.array([float(r["mean_success_duration_s"]) for r in scoring])
        ok = np.array([r["outcome"] == "success" for r in scoring], dtype=bool)  # a mask even with no episode
        ep_dur = np.array([float(r["duration_s"]) for r in scoring])
    except (KeyError, TypeError, ValueError) as exc:  # TypeError: a row cut short, its last cells None
        raise FigureError(f"{met_p}: bad metrics column ({exc})") from exc
    return {"dir": run_dir, "config": cfg, "setup": setup, "gamma": gamma, "seed": seed, "window": window,
            "success_rate": sr, "duration": dur, "success": ok, "episode_duration": ep_dur}


def _config_fields(cfg_p: Path, cfg: Any) -> tuple[str, float, int | None, int]:
    """The setup, gamma, seed and success window of a run's config.json (the defaults where a field is missing);
    a FigureError names the file and the field that is not what a run writes."""
    if not isinstance(cfg, dict) or not isinstance(cfg.get("agent", {}), dict):
        raise FigureError(f"{cfg_p}: expected a run's configuration, a JSON object with an 'agent' object")
    agent = cfg.get("agent", {})
    setup, gamma = agent.get("setup", "?"), agent.get("gamma", math.nan)
    seed, window = cfg.get("seed"), cfg.get("window", 50)

    def whole(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    for name, value, ok, want in (
            ("agent.setup", setup, isinstance(setup, str), "a setup name"),
            ("agent.gamma", gamma, isinstance(gamma, int | float) and not isinstance(gamma, bool), "a number"),
            ("seed", seed, seed is None or whole(seed), "a whole number"),
            ("window", window, whole(window) and window >= 1, "a whole number >= 1")):
        if not ok:
            raise FigureError(f"{cfg_p}: {name} must be {want}, got {value!r}")
    return setup, float(gamma), seed, window


def distinct_runs(run_dirs: Sequence[Path]) -> list[Path]:
    """`run_dirs` without repeats, in order: one folder given twice (RUN and RUN/, or through a link) is one seed."""
    seen: set[Path] = set()
    out = []
    for d in map(Path, run_dirs):
        if d.resolve() not in seen:
            seen.add(d.resolve())
            out.append(d)
    return out


def one_window(runs: list[dict]) -> int:
    """The success window every one of `runs` (`load_run`'s) was scored with; a FigureError names two whose windows
    differ, as their success rates count goals over different spans, which one curve, label or table cannot mix."""
    first = runs[0]
    other = next((r for r in runs if r["window"] != first["window"]), None)
    if other is not None:
        raise FigureError(f"{first['dir']} has a success window of {first['window']}, {other['dir']} one of "
                          f"{other['window']}: runs of different windows are not combined; "
                          "give each window's runs on their own")
    return first["window"]


def group_runs(runs: list[dict]) -> dict[tuple[str, float], list[dict]]:
    groups: dict[tuple[str, float], list[dict]] = defaultdict(list)
    for r in runs:
        groups[(r["setup"], r["gamma"])].append(r)
    return dict(sorted(groups.items()))


def _stack(runs: list[dict], key: str) -> np.ndarray:
    n = min(len(r[key]) for r in runs)
    return np.stack([r[key][:n] for r in runs])


def _plot(groups: dict, key: str, ylabel: str, title: str, path: Path, label_of, window: int | None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for gkey, runs in groups.items():
        y = _stack(runs, key)
        x = np.arange(1, y.shape[1] + 1)
        with np.errstate(all="ignore"):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                mean, lo, hi = np.nanmean(y, 0), np.nanmin(y, 0), np.nanmax(y, 0)
        line, = ax.plot(x, mean, label=f"{label_of(gkey)} (n={len(runs)})")
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
    n = max(_stack(runs, key).shape[1] for runs in groups.values())
    if window and window <= n:
        ax.axvline(window, color="0.5", linestyle=":", linewidth=1)
    ax.set_xlim(1, max(n, 2))  # the axis spans the trials run, not the paper's 200
    ax.set_xlabel("trial")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    try:
        with atomic.replacing(path) as tmp:  # a unique temporary name, fsynced, renamed over the figure
            fig.savefig(tmp)
    finally:
        plt.close(fig)
    return path


def _at(y: np.ndarray, trial: int) -> str:
    if y.shape[1] < trial:
        return "-"
    v = y[:, trial - 1]
    return f"{np.mean(v):.2f} ± {np.std(v):.2f}"


def _raw(runs: list[dict], a: int, b: int) -> str:
    """The share of successful scoring episodes in trials a+1..b, which every one of `runs` has run."""
    vals = [float(np.mean(r["success"][a:b])) for r in runs]
    return f"{np.mean(vals):.2f}" if vals and b > a else "-"


def summary_rows(groups: dict) -> list[dict]:
    rows = []
    for (setup, gamma), runs in groups.items():
        sr = _stack(runs, "success_rate")
        dur = _stack(runs, "duration")
        n = sr.shape[1]
        first90 = []
        for r in runs:
            hit = np.nonzero(r["success_rate"] >= 0.9)[0]
            first90.append(int(hit[0]) + 1 if hit.size else None)
        lo_t = 100 if n >= 101 else n // 2 + 1
        late = sr[:, lo_t - 1:200]
        last_dur = dur[:, -1]
        rows.append({
            "setup": setup, "gamma": gamma, "seeds": len(runs), "trials": n,
            "sr@20": _at(sr, 20), "sr@50": _at(sr, 50), "sr@100": _at(sr, 100), "sr@200": _at(sr, 200),
            "sr_final": _at(sr, n), "sr_mean_late": f"{np.mean(late):.2f} (trials {lo_t}-{min(n, 200)})",
            # over the trials every seed has, as the curves; a group of fewer than 20 says how many
            "raw_first20": _raw(runs, 0, min(20, n)) + ("" if n >= 20 else f" (trials 1-{n})"),
            "raw_last50": _raw(runs, max(0, n - 50), n),
            "first_trial_sr>=0.9": ", ".join("-" if v is None else str(v) for v in first90),
            "success_duration_final_s": f"{np.nanmean(last_dur):.1f}" if np.any(np.isfinite(last_dur)) else "-",
        })
    return rows


def make_figures(run_dirs: list[Path], out: Path, extra_md: str = "") -> list[Path]:
    """fig2_success_rate.png (all configurations), fig3_duration.png (each setup run at two gammas or more, by gamma:
    setup iv in the paper's grid), summary.csv, report.md.

    A figure these runs do not make (Fig. 3 without two gammas of one setup) is removed from `out`, where an earlier
    call may have left it, and the report says it is not drawn."""
    if not run_dirs:
        raise FigureError("no run folders given")
    runs = [load_run(d) for d in distinct_runs(run_dirs)]
    runs = [r for r in runs if len(r["success_rate"])]
    if not runs:
        raise FigureError("the run folders hold no scoring episodes yet")
    window = one_window(runs)
    out = Path(out)
    try:
        atomic.make_folder(out, "output folder", choose="choose another --out")
    except atomic.OutputPathError as e:
        raise FigureError(str(e)) from None
    groups = group_runs(runs)
    paths = []
    fig2 = {k: v for k, v in groups.items() if _fig2(k[1])} or groups
    paths.append(_plot(fig2, "success_rate", f"success rate (last {count(window, 'scoring episode')})",
                       FIG2[1], out / FIG2[0], lambda k: f"setup {k[0]}", window))
    # Fig. 3 compares discounts: the setups run at two gammas or more (the paper's grid: setup iv), else nothing.
    gammas_of = defaultdict(set)
    for setup, gamma in groups:
        gammas_of[setup].add(gamma)
    fig3 = {k: v for k, v in groups.items() if len(gammas_of[k[0]]) > 1}
    if fig3:
        paths.append(_plot(fig3, "duration", "mean duration of last 50 successful episodes (s)",
                           FIG3[1], out / FIG3[0], lambda k: f"setup {k[0]}, gamma {k[1]:g}", None))
    drawn = [fig for fig in FIGURES if out / fig[0] in paths]
    for name, _ in (fig for fig in FIGURES if fig not in drawn):
        # An earlier grid's figure, of other runs: left beside this summary and report, it would contradict them.
        # The runs it was drawn from are kept, so it can be drawn again.
        (out / name).unlink(missing_ok=True)
    rows = summary_rows(groups)
    atomic.write_csv(out / "summary.csv", list(rows[0]), rows)
    curves = []
    for (setup, gamma), rs in groups.items():
        sr, dur = _stack(rs, "success_rate"), _stack(rs, "duration")
        for t in range(sr.shape[1]):
            with np.errstate(all="ignore"):
                d = dur[:, t]
                d_mean = float(np.mean(d[np.isfinite(d)])) if np.any(np.isfinite(d)) else math.nan
            curves.append({"setup": setup, "gamma": gamma, "trial": t + 1, "seeds": len(rs),
                           "success_rate_mean": f"{np.mean(sr[:, t]):.4f}", "success_rate_min": f"{np.min(sr[:, t]):.4f}",
                           "success_rate_max": f"{np.max(sr[:, t]):.4f}", "success_duration_mean_s": f"{d_mean:.2f}"})
    atomic.write_csv(out / "curves.csv", list(curves[0]), curves)
    paths += [out / "summary.csv", out / "curves.csv"]
    paths.append(write_report(out / "report.md", rows, window, extra_md, what_you_see(groups), drawn))
    return paths


def _fig2(gamma: float) -> bool:
    """Whether runs at `gamma` are Fig. 2's (its discount, FIG2_GAMMA)."""
    return abs(gamma - FIG2_GAMMA) < 1e-9


VISIBLE = 0.05  # the smallest difference of success rates that the report calls one setup above another


def what_you_see(groups: dict) -> str:
    """One paragraph on Fig. 2's ordering: each setup's mean success rate (at FIG2_GAMMA, mean over seeds) over the second
    half of the trials all its curves reach, its share of scoring successes up to there, and whether the paper's order
    holds there: iv above ii and iii, ii above i. A half, not the last trial: one point of a short window's curve swings
    by 1/window with every episode. ii against iii is not judged: in the paper ii is at about 70 % after a few trials
    while iii "starts more slowly but leads after 200 trials to a success rate near 100%", so which is higher depends
    on how long the run is."""
    fig2 = {setup: runs for (setup, gamma), runs in groups.items() if _fig2(gamma)}
    if not fig2:
        return ""
    n = min(len(r["success_rate"]) for runs in fig2.values() for r in runs)
    if n == 0:
        return ""
    lo = n // 2  # the second half: trials lo+1 .. n
    level = {s: float(np.mean([r["success_rate"][lo:n].mean() for r in runs])) for s, runs in fig2.items()}
    share = {s: (int(sum(r["success"][:n].sum() for r in runs)), n * len(runs)) for s, runs in fig2.items()}
    parts = [f"{s} {level[s]:.2f} ({a} of {count(b, 'scoring episode')} won in trials 1-{n})"
             for s, (a, b) in sorted(share.items())]
    span = f"trials {lo + 1}-{n}"
    text = (f"What Fig. 2 shows (gamma {FIG2_GAMMA:g}): over {span}, the second half of what all its curves reach, the mean "
            "success rates are " + ", ".join(parts))
    if all(s in level for s in ("i", "ii", "iii", "iv")):
        holds = (level["iv"] - max(level["ii"], level["iii"]) >= VISIBLE and level["ii"] - level["i"] >= VISIBLE)
        text += (f". The paper's order, iv above ii and iii and ii above i (each by at least {VISIBLE:g}; ii against iii "
                 f"depends on the run's length), {'holds' if holds else 'does not hold'} over {span}.")
    return text + "\n"


def write_report(path: Path, rows: list[dict], window: int, extra_md: str = "", seen: str = "",
                 figures: Sequence[tuple[str, str]] = ()) -> Path:
    """report.md: the summary table beside the paper, then `seen` (`what_you_see`), links to `figures` ((file name
    beside the report, title) of those drawn), a line saying so where Fig. 3 is not among them, and `extra_md`."""
    lines = ["# imitq results beside the paper", "",
             f"Success rate: goals over the last {count(window, 'scoring episode')}, the history starting as "
             f"{count(window, 'failure')},",
             f"so before trial {window} the curve is capped at trial/{window}. 'raw first 20' is the plain share of",
             "successful scoring episodes in trials 1-20 (the paper's 'almost at once'), 'raw last 50' the share in the",
             "last 50 trials, both over the trials every seed of the row has run (a row of fewer than 20 names its",
             "span); mean ± std over seeds.", "",
             "| setup | gamma | seeds | trials | sr@20 | sr@50 | sr@100 | sr@200 | mean sr (trials 100-200, or 2nd half) "
             "| raw first 20 | raw last 50 | first trial sr>=0.9 | success duration at end (s) | paper |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        paper = PAPER.get(r["setup"], "") if _fig2(r["gamma"]) else "Fig. 3"
        lines.append(f"| {r['setup']} | {r['gamma']:g} | {r['seeds']} | {r['trials']} | {r['sr@20']} | {r['sr@50']} "
                     f"| {r['sr@100']} | {r['sr@200']} | {r['sr_mean_late']} | {r['raw_first20']} "
                     f"| {r['raw_last50']} | {r['first_trial_sr>=0.9']} | {r['success_duration_final_s']} | {paper} |")
    lines += ["", f"Paper, Fig. 3: {PAPER_FIG3}.", f"Paper, §7.3: {PAPER_ROBOT}.", ""]
    if seen:
        lines += [seen]
    for name, title in figures:
        lines += [f"![{title}]({name})", ""]
    if FIG3 not in figures:
        lines += ["Fig. 3 is not drawn: these runs hold no setup at two or more discounts (gammas).", ""]
    if extra_md:
        lines += [extra_md, ""]
    atomic.write_text(path, "\n".join(lines))
    return path
