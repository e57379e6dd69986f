"""experiments/sweep.py: a typo in the grid is one line and exit 2 before any run starts; its table's rows."""

from __future__ import annotations

import pytest

from tests.conftest import experiment_script


def _sweep():
    return experiment_script("sweep")


def test_seed_ranges():
    assert _sweep().parse_seeds("0-2,5") == [0, 1, 2, 5]


@pytest.mark.parametrize(("extra", "match"), [
    (["--seeds", "zz"], "--seeds: expected seeds in [0, 4294967295] like 0-4"),
    (["--variant", "x:bogus=1"], "--variant: AgentConfig"),
    (["--variant", "x:features.nope=2"], "--variant: FeatureConfig"),
    (["--variant", "gamma=0.9"], "--variant: bad variant"),
    # the sweep's --setup and --gamma name its folders and table: a variant's own had run under another's label
    (["--variant", "b:setup=i"], "--variant: variant 'b' sets setup: give --setup / --gamma"),
    (["--variant", "a:gamma=0.5"], "--variant: variant 'a' sets gamma"),
    (["--variant", "a", "--variant", "a:eta=0.1"], "--variant: variant name(s) a given twice"),
    (["--variant", "../../evil"], "--variant: bad variant '../../evil'"),  # it had written outside --out
    (["--variant", ".."], "--variant: bad variant '..'"),
    (["--seeds", "4294967296"], "--seeds: expected seeds in [0, 4294967295]"),  # a traceback, exit 1
    (["--seeds", "0-4294967296"], "--seeds: expected seeds in [0, 4294967295]"),
    (["--teacher-data", "MISSING"], "--teacher-data: teacher dataset not found"),
])
def test_bad_grids_exit_2_before_any_run(tmp_path, capsys, extra, match):
    out = tmp_path / "sweep"
    argv = ["--teacher-data", str(tmp_path / "no-teacher"), "--out", str(out), "--trials", "1", "--seeds", "0"]
    argv += [str(tmp_path / a) if a == "MISSING" else a for a in extra]
    with pytest.raises(SystemExit) as exc:
        _sweep().main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert ": error: " in err[-1] and match in err[-1]  # argparse names the program after sys.argv[0]
    assert not any(out.rglob("metrics.csv"))  # no run got as far as a trial


def test_variant_values_take_their_declared_types():
    _, agent = _sweep().variant_config("iv", 0.98, "v:eta=1,symmetry=false,features.resolution_1d=12")
    assert agent.eta == 1.0 and isinstance(agent.eta, float) and agent.symmetry is False
    assert agent.features.resolution_1d == 12
    with pytest.raises(ValueError, match="features.resolution_1d expects a whole number"):
        _sweep().variant_config("iv", 0.98, "v:features.resolution_1d=1.5")


def test_an_output_folder_in_a_file_exits_2_before_any_run(tmp_path, capsys):
    precious = tmp_path / "notes.txt"
    precious.write_text("mine")
    for out in (precious, precious / "sweep"):
        with pytest.raises(SystemExit) as exc:
            _sweep().main(["--teacher-data", str(tmp_path / "no-teacher"), "--out", str(out), "--trials", "1",
                           "--seeds", "0"])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert f"error: --out {out}: a file is in the way" in err[-1], err
    assert precious.read_text() == "mine"


def test_fewer_trials_than_a_run_holds_exit_2_and_keep_the_run(tmp_path, capsys):
    import numpy as np

    from imitq.dataset import save_teacher_dataset
    from imitq.replay import Episode

    teacher = tmp_path / "teacher"
    rng = np.random.default_rng(0)
    save_teacher_dataset(teacher, [Episode(rng.normal(size=(3, 27)), np.zeros(2, int), -np.ones(2), True,
                                           source="teacher", outcome="success")], info={"teacher": "scripted"})
    argv = ["--teacher-data", str(teacher), "--out", str(tmp_path / "sweep"), "--setup", "i", "--seeds", "0"]
    assert _sweep().main([*argv, "--trials", "2"]) == 0
    metrics = next((tmp_path / "sweep").rglob("metrics.csv"))
    kept = metrics.read_text()
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        _sweep().main([*argv, "--trials", "1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "cannot resume to 1 trial, the run has done 2 already" in err[-1], err
    assert metrics.read_text() == kept


def test_a_seed_without_a_goal_is_a_dash_not_a_nan_over_the_whole_row():
    scored = {"n": 30, "early": 12, "late": 9, "late_n": 10, "first": 5, "final_rate": 0.5, "duration": 120.0}
    none = {"n": 30, "early": 0, "late": 0, "late_n": 10, "first": None, "final_rate": 0.0, "duration": float("nan")}
    assert _sweep().table_row("paper", [scored, none, {**scored, "duration": 140.0, "first": 7}]) == (
        "| paper | 24 of 60 | 18 of 30 | 5, -, 7 | 0.50, 0.00, 0.50 | 130.0 (2 of 3) |")
    assert _sweep().table_row("i", [none]) == "| i | 0 of 20 | 0 of 10 | - | 0.00 | - |"


def test_a_seed_without_a_goal_prints_null_not_nan():
    import json

    none = {"variant": "i", "n": 2, "early": 0, "late": 0, "late_n": 0, "first": None, "final_rate": 0.0,
            "duration": float("nan"), "seed": 0, "wall_s": 1.5}

    def refuse(token):
        raise ValueError(f"not strict JSON: {token}")

    from imitq.experiment import strict_json

    line = json.loads(strict_json(none), parse_constant=refuse)
    assert line["duration"] is None and line["wall_s"] == 1.5 and line["first"] is None
