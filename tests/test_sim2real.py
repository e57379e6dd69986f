"""Re-tuning the simulated gait to a (made-up) real robot's measured displacements."""

import json
import re

import numpy as np
import pytest

from tasks.calibrate import measure_primitives
from tasks.gait import GaitParams
from tasks.sim2real import main, tune_gait
from tests.conftest import handcoded_durations

CALIBRATION = {"walk_forward": {"dx": 0.10, "dy": 0.0, "dyaw": 0.0},  # a robot 20 % shorter in stride and turn
               "walk_backward": {"dx": -0.07, "dy": 0.0, "dyaw": 0.0},
               "turn_right": {"dx": 0.0, "dy": 0.0, "dyaw": -25.0},
               "turn_left": {"dx": 0.0, "dy": 0.0, "dyaw": 25.0}}


def test_tune_gait_matches_the_targets():
    params, report = tune_gait(CALIBRATION, n=3, iterations=3)
    for field, r in report.items():
        assert abs(r["after"] / r["target"] - 1) < 0.08, (field, r)
        assert abs(r["after"] - r["target"]) < abs(r["before"] - r["target"]), (field, r)
    assert params.stride_forward < GaitParams().stride_forward  # 10 cm is less than the nominal 12.6 cm
    # The tuner's own report aside: the returned gait, simulated afresh (other starts, another seed), walks and turns
    # as measured, in calibration units (m, deg) and with each primitive's sign, where the nominal gait does not.
    want = {"walk_forward": (0, 10.0), "walk_backward": (0, -7.0), "turn_right": (2, -25.0), "turn_left": (2, 25.0)}
    tuned = measure_primitives(6, seed=1, params=params)["primitives"]
    nominal = measure_primitives(6, seed=1)["primitives"]
    for action, (c, target) in want.items():  # measure_primitives reports cm, cm, deg
        assert tuned[action]["mean"][c] == pytest.approx(target, rel=0.06), (action, tuned[action]["mean"])
        assert nominal[action]["mean"][c] != pytest.approx(target, rel=0.1), (action, nominal[action]["mean"])


def test_the_hand_coded_behaviour_scores_on_the_tuned_gait_in_the_time_its_shorter_steps_take():
    # What the simulation trains and evaluates on for that robot: every scoring-test goal still scored, later than on
    # the nominal gait (its walks and turns are about 20-25 % shorter, so more of them), but not by more than that.
    params, _ = tune_gait(CALIBRATION, n=3, iterations=3)
    tuned, nominal = (float(np.mean(handcoded_durations(range(10), **kw))) for kw in ({"gait_params": params}, {}))
    assert 1.05 * nominal < tuned < 1.5 * nominal, (tuned, nominal)


def test_cli_rejects_a_bad_file(tmp_path, capsys):
    bad = tmp_path / "calib.json"
    bad.write_text(json.dumps({"schema": "nope"}))
    with pytest.raises(SystemExit) as err:
        main([str(bad), "--out", str(tmp_path / "gait.json")])
    assert err.value.code == 2
    assert "schema" in capsys.readouterr().err
    assert not (tmp_path / "gait.json").exists()


def test_cli_refuses_an_out_it_cannot_write_before_fitting(tmp_path, capsys):
    calib = tmp_path / "calib.json"
    calib.write_text("{}")  # not a calibration: an --out refused first never reads it
    (tmp_path / "note").write_text("mine")
    for out, says in ((tmp_path, "is a folder; give a file name"),
                      (tmp_path / "note" / "gait.json", "is a file, so no file can be written there")):
        with pytest.raises(SystemExit) as err:
            main([str(calib), "--out", str(out)])
        assert err.value.code == 2
        e = capsys.readouterr().err
        assert e.startswith(f"error: --out {out}") and says in e and e.count("\n") == 1, e
    assert (tmp_path / "note").read_text() == "mine"


@pytest.mark.parametrize("flag, value", [("--iterations", "0"), ("--iterations", "-2"), ("--n", "0")])
def test_cli_refuses_a_fit_of_nothing(tmp_path, capsys, flag, value):
    # --iterations 0 wrote the untuned gait as "the fit"; the calibration is never read, nothing is written.
    with pytest.raises(SystemExit) as err:
        main([str(tmp_path / "calib.json"), "--out", str(tmp_path / "gait.json"), flag, value])
    assert err.value.code == 2
    assert f"argument {flag}: expected a whole number >= 1, got '{value}'" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_cli_refuses_an_abbreviated_option(tmp_path, capsys):
    with pytest.raises(SystemExit) as err:  # --iter would otherwise stand for --iterations
        main([str(tmp_path / "calib.json"), "--out", str(tmp_path / "gait.json"), "--iter", "2"])
    assert err.value.code == 2 and "unrecognized arguments: --iter 2" in capsys.readouterr().err


def _calibration_file(tmp_path, means: dict, **timing) -> str:
    """A calibration file as `imitq hardware calibrate` writes it, each primitive measured twice at its mean."""
    from tasks.hardware.calibrate import build_calibration

    doc = build_calibration({a: [dict(m), dict(m)] for a, m in means.items()}, **timing)
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(doc))
    return str(path)


@pytest.mark.parametrize("action, key, value, says", [
    ("walk_backward", "dx", 0.07, "walk_backward must move the robot backward by at least 0.03 m, got 0.07"),
    ("walk_forward", "dx", 0.0, "walk_forward must move the robot forward by at least 0.03 m, got 0.0"),
    ("turn_right", "dyaw", 25.0, "turn_right must move the robot clockwise (negative) by at least 5 deg"),
    ("turn_left", "dyaw", 2.0, "turn_left must move the robot counter-clockwise (positive) by at least 5 deg"),
])
def test_cli_refuses_a_primitive_measured_the_wrong_way_or_not_at_all(tmp_path, capsys, action, key, value, says):
    # A sign typed wrong (or the commands sent to the wrong primitives) had been fitted as if right, since the fit
    # reads magnitudes; a robot that did not move had calibrated a gait that barely walks.
    means = {a: dict(m) for a, m in CALIBRATION.items()}
    means[action][key] = value
    with pytest.raises(SystemExit) as err:
        main([_calibration_file(tmp_path, means), "--out", str(tmp_path / "gait.json")])
    assert err.value.code == 2
    e = capsys.readouterr().err
    assert f"primitives.{action}.mean.{key}: {says}" in e and e.count("\n") == 1, e
    assert not (tmp_path / "gait.json").exists()


@pytest.mark.parametrize("timing, says", [
    ({"hold_s": 10.0}, "hold_s: the primitives were timed 10.0 s, the simulation's macro action 3.2 s"),
    ({"pause_s": -3.0}, "pause_s: expected the seconds the executor timed, in (0, 60], got -3.0"),
])
def test_cli_refuses_primitives_timed_otherwise_than_the_simulation(tmp_path, capsys, timing, says):
    with pytest.raises(SystemExit) as err:
        main([_calibration_file(tmp_path, CALIBRATION, **timing), "--out", str(tmp_path / "gait.json")])
    assert err.value.code == 2
    e = capsys.readouterr().err
    assert says in e and e.count("\n") == 1, e
    assert not (tmp_path / "gait.json").exists()


def test_cli_writes_no_gait_when_the_fit_misses_its_target(tmp_path, capsys):
    # 0.9 m a walk is within what a calibration file may hold, but not what the gait model reaches (37 cm after the
    # three iterations): the fit had been written as if fitted, with exit 0.
    means = {a: dict(m) for a, m in CALIBRATION.items()}
    means["walk_forward"]["dx"] = 0.9
    with pytest.raises(SystemExit) as err:
        main([_calibration_file(tmp_path, means), "--out", str(tmp_path / "gait.json"), "--n", "3"])
    assert err.value.code == 1
    out, e = capsys.readouterr()
    assert re.search(r"the fit missed (\w+, )*stride_forward(, \w+)* by more than 5% after 3 iteration\(s\); "
                     r"nothing written", e), e
    assert "stride_forward   target 0.900 m" in out
    assert not (tmp_path / "gait.json").exists()
