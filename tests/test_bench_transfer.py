"""benchmarks/bench_transfer.py's sums over one condition's policies, and its one-line errors (no episode is played)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_transfer.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_transfer", _PATH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_conditions_policies_pool_their_episodes_not_their_means(bench):
    a = {"episodes": 10, "durations": [100.0] * 9, "training_ok": 7, "situations": 10}
    b = {"episodes": 10, "durations": [200.0], "training_ok": 2, "situations": 10}
    total = bench.combine([a, b])
    f = bench.figures(total)
    assert f["scoring"] == 10 and f["duration"] == pytest.approx(110.0) and f["training"] == pytest.approx(0.45)
    assert bench.cell_text(total) == "10/20, 110 s; 45 %"
    empty = bench.combine([{"episodes": 10, "durations": [], "training_ok": 0, "situations": 0}])
    none = bench.figures(empty)
    assert none["scoring"] == 0 and math.isnan(none["duration"]) and math.isnan(none["training"])
    assert bench.cell_text(empty) == "0/10, -; -"  # the README's tables print a missing figure so, not "nan s"


def test_bad_arguments_are_one_line(bench, tmp_path, capsys):
    assert bench.main(["--columns", "camera"]) == 2
    assert "--columns must include ground_truth" in capsys.readouterr().err
    assert bench.main(["--policy", "nameonly"]) == 2
    assert capsys.readouterr().err.strip() == "bench_transfer: --policy expects NAME=PATH, got 'nameonly'"
    assert bench.main(["--policy", f"a={tmp_path / 'missing.json'}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("bench_transfer: --policy a: ")
