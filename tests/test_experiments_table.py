"""experiments/table.py: the README's results rows computed from run folders (metrics.csv + config.json)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from imitq.experiment import _Progress
from tests.conftest import experiment_script


def _table():
    return experiment_script("table")


def _run(tmp: Path, seed: int, outcomes: list[str], window: int = 50) -> Path:
    """A run folder whose scoring episodes have `outcomes`, its success rate kept by the experiment's own window."""
    d = tmp / f"seed{seed}"
    d.mkdir()
    (d / "config.json").write_text(json.dumps({"seed": seed, "agent": {"setup": "iv", "gamma": 0.98}, "window": window}))
    prog = _Progress(window, 50)
    with open(d / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ["trial", "kind", "outcome", "duration_s", "success_rate", "mean_success_duration_s"])
        w.writeheader()
        for t, o in enumerate(outcomes):
            w.writerow({"trial": t, "kind": "training", "outcome": "timeout", "duration_s": 300, "success_rate": 0,
                        "mean_success_duration_s": "nan"})
            prog.add("scoring", o, 100.0 + t)
            w.writerow({"trial": t, "kind": "scoring", "outcome": o, "duration_s": 100.0 + t,
                        "success_rate": prog.success_rate,
                        "mean_success_duration_s": prog.mean_success_duration})
    return d


def test_rows_count_trials_and_read_the_papers_window(tmp_path):
    table = _table()
    # seed 1: goals from trial 11 on; seed 2: goals from trial 31 on (80 trials each)
    a = _run(tmp_path, 1, ["timeout"] * 10 + ["success"] * 70)
    b = _run(tmp_path, 2, ["failure"] * 30 + ["success"] * 50)
    out = table.rows([a, b])
    assert len(out) == 3
    cells = [c.strip() for c in out[2].strip("|").split("|")]
    assert cells[:3] == ["iv", "0.98", "2 x 80"]
    assert cells[3] == "25 % (10, 0 of 20)"
    assert cells[4] == "91.7 % (110 of 120; trials 21-80)"
    # window 50 starting as 50 failures: at trial 50, 40 and 20 goals; at trial 70, 50 and 40 of the last 50
    assert cells[5] == "0.60 (0.40-0.80)"
    assert cells[6] == "0.90 (0.80-1.00)"
    assert cells[7] == "2 of 2"
    assert cells[8] == "11, 31"
    durations = [100.0 + t for t in range(10, 80)] + [100.0 + t for t in range(30, 80)]
    assert cells[9] == f"{sum(durations) / len(durations):.1f}"


def test_short_runs_have_no_trial_50_or_70(tmp_path):
    out = _table().rows([_run(tmp_path, 3, ["success"] * 40)])
    cells = [c.strip() for c in out[2].strip("|").split("|")]
    assert cells[5] == cells[6] == "-"


def test_paths_that_hold_no_run_are_one_line_and_exit_2(tmp_path, capsys):
    table = _table()
    assert table.main([str(tmp_path / "missing")]) == 2
    assert table.main([str(tmp_path)]) == 2  # a folder, but not a run
    err = capsys.readouterr().err.splitlines()
    assert err == [line for line in err if line.startswith("table.py: error: ")] and len(err) == 2
    assert "missing" in err[0] and "metrics.csv" in err[1]
    _run(tmp_path, 0, ["success"])
    assert table.main([str(tmp_path / "seed0"), str(tmp_path)]) == 0  # a glob may also match non-run entries
    assert "| iv | 0.98 | 1 x 1 |" in capsys.readouterr().out


def test_a_damaged_run_folder_is_named_in_one_line_and_exit_2(tmp_path, capsys):
    d = _run(tmp_path, 0, ["success"])
    (d / "config.json").write_text('{"agent": {"gamma": "x"}}')
    assert _table().main([str(d)]) == 2
    err = capsys.readouterr().err
    assert err == f"table.py: error: {d / 'config.json'}: agent.gamma must be a number, got 'x'\n", err


def test_a_run_without_scoring_episodes_is_left_out_in_one_line(tmp_path, capsys):
    table = _table()
    zero, run = _run(tmp_path, 0, []), _run(tmp_path, 1, ["success"] * 3)
    assert table.main([str(zero), str(run)]) == 0
    captured = capsys.readouterr()
    assert captured.err == f"table.py: note: {zero}: no scoring episode yet; left out\n"
    assert "| iv | 0.98 | 1 x 3 |" in captured.out
    assert table.main([str(zero)]) == 2
    assert capsys.readouterr().err == "table.py: error: the run folders hold no scoring episodes yet\n"


def test_a_folder_given_twice_is_one_seed_and_windows_are_not_mixed(tmp_path, capsys):
    table = _table()
    a = _run(tmp_path, 1, ["success"] * 30)
    b = _run(tmp_path, 2, ["failure"] * 10)  # a shorter seed: trials 1-10 of each count
    out = table.rows([a, Path(f"{a}/"), a, b])
    cells = [c.strip() for c in out[2].strip("|").split("|")]
    assert cells[2] == "2 x 10" and cells[3] == "50 % (10, 0 of 10)", cells
    c = _run(tmp_path, 3, ["success"] * 3, window=10)
    assert table.main([str(a), str(c)]) == 2
    assert capsys.readouterr().err == (f"table.py: error: {a} has a success window of 50, {c} one of 10: runs of "
                                       "different windows are not combined; give each window's runs on their own\n")


def test_help_of_table_and_of_each_figure_script(capsys):
    """`--help` prints the script's own usage (table.py took it for a path; fig3.py showed fig2.py's description)."""
    import os
    import subprocess
    import sys

    assert _table().main(["--help"]) == 0
    assert capsys.readouterr().out.startswith("usage: python experiments/table.py RUN_DIR")
    root = Path(__file__).resolve().parents[1]
    for name, fig in (("fig2", "Fig. 2 of the paper"), ("fig3", "Fig. 3 of the paper")):
        done = subprocess.run([sys.executable, str(root / "experiments" / f"{name}.py"), "--help"], cwd=root,
                              env={**os.environ, "PYTHONPATH": str(root)}, capture_output=True, text=True, check=True)
        assert done.stdout.startswith(f"usage: python experiments/{name}.py") and fig in done.stdout, done.stdout


def test_figure_scripts_check_their_seeds_before_any_run(capsys):
    with pytest.raises(SystemExit) as exc:
        experiment_script("fig2").main(["--first-seed", "-1"])
    assert exc.value.code == 2
    assert "python experiments/fig2.py: error: argument --first-seed: expected a whole number in [0, 4294967295]" in \
        capsys.readouterr().err
