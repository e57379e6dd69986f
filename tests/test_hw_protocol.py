"""The paper's real-robot protocol, dry-run against the emulator: trials alternate a training and a scoring episode,
a crash loses nothing but the trial in progress, and the progress line shows trial, success rate and battery time."""

from __future__ import annotations

import csv
import io
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from tasks.hardware import make_robot_env  # noqa: E402
from tasks.hardware.emulator import DmControlBackend, Emulator, PtyServer  # noqa: E402
from tasks.hardware.executor import MACRO_ACTION_S  # noqa: E402
from tasks.hardware.progress import TrialProgress, battery_swapped, read_battery  # noqa: E402
from tests.conftest import SMALL  # noqa: E402

# A full run dry-runs at the robot's own pace (speed-up 1) with 3-action episodes (about 2 minutes for 3 trials); CI at
# speed-up 20 (as tests/test_hw_emulator.py: a late STOP on a loaded machine stays within the hold tolerance) with
# 10-action episodes. The protocol's episodes are 300 s.
SPEEDUP = 20.0 if SMALL else 1.0
EPISODE_S = (10 if SMALL else 3) * MACRO_ACTION_S


def test_progress_line_and_battery_clock(tmp_path):
    out = io.StringIO()
    p = TrialProgress(out)
    p.on_run_start({"trials": 200, "window": 20}, tmp_path)
    p.on_episode_end(0, "training", 0, "failure", -410.0, 10, 36.0, 0.0)
    p.on_episode_end(0, "scoring", 1, "success", 980.0, 20, 72.0, 1.0)
    assert out.getvalue() == "trial 1/200: training failure, scoring success; success rate 1.00 (last 20 scoring); " \
                             "battery 0:01:48\n"
    again = TrialProgress(io.StringIO())  # a resumed run picks the battery clock up
    again.on_run_start({"trials": 200, "window": 20}, tmp_path)
    assert again.robot_s == pytest.approx(30 * MACRO_ACTION_S)
    from tasks.hardware.cli import main

    out = io.StringIO()
    assert main(["battery", "--run", str(tmp_path)], stdout=out) == 0 and "1.8 min" in out.getvalue()
    assert main(["battery", "--run", str(tmp_path), "--swapped"], stdout=io.StringIO()) == 0
    assert main(["battery", "--run", str(tmp_path / "typo")], stdout=io.StringIO()) == 2  # not a clock at 0.0
    assert not (tmp_path / "typo").exists()
    assert read_battery(tmp_path)["robot_s"] == 0.0 and read_battery(tmp_path)["swapped"]
    battery_swapped(tmp_path)
    assert read_battery(tmp_path)["robot_s"] == 0.0
    # the swaps above came while `p`'s run was live (at a reset prompt): its next episode counts from them
    p.on_episode_end(1, "training", 2, "failure", -410.0, 5, 18.0, 1.0)
    assert read_battery(tmp_path)["robot_s"] == pytest.approx(5 * MACRO_ACTION_S)
    # Ctrl-C three actions into the next episode: the run ends there (the learner calls on_run_end in its `finally`),
    # and the robot time those actions took is on the clock, though the resumed run plays the episode again.
    for _ in range(3):
        p.on_step(None, 0, -1.0, {})
    p.on_run_end()
    assert read_battery(tmp_path)["robot_s"] == pytest.approx(8 * MACRO_ACTION_S)


@pytest.mark.slow
def test_trials_alternate_and_resume_after_a_crash(tmp_path):
    from imitq import cli as imitq_cli
    from imitq.agent import setup_config
    from imitq.callbacks import Hooks
    from imitq.experiment import ExperimentConfig, run_experiment

    emulator = Emulator(DmControlBackend(seed=0), speedup=SPEEDUP, hold_tolerance=0.9)
    run = tmp_path / "run"
    lines: list[str] = []
    with PtyServer(emulator) as server:
        url = f"serial://{server.path}"

        def run_trials(trials: int, resume: bool) -> dict:
            train = make_robot_env(url, task="training", time_limit_s=EPISODE_S)
            test = make_robot_env(url, task="scoring_test", time_limit_s=EPISODE_S)
            progress = TrialProgress(io.StringIO())
            try:
                cfg = ExperimentConfig(agent=setup_config("iii"), trials=trials, seed=0, window=20)
                summary = run_experiment(cfg, run, imitq_cli.soccer_state_spec(), train_env=train, test_env=test,
                                         callbacks=[Hooks(progress)], resume=resume)
            finally:
                train.close()
                test.close()
            lines.extend(progress.lines)
            return summary

        run_trials(2, resume=False)
        # The process dies here (a crash, a battery swap); the operator starts it again with --resume.
        summary = run_trials(3, resume=True)
    assert summary["resumed_from_trial"] == 2
    with open(run / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(int(r["trial"]), r["kind"]) for r in rows] == [(t, k) for t in range(3) for k in ("training", "scoring")]
    assert [line.split(":")[0] for line in lines] == ["trial 1/2", "trial 2/2", "trial 3/3"]
    assert all("success rate" in line and "battery 0:" in line for line in lines)
    robot_s = sum(int(r["actions"]) for r in rows) * MACRO_ACTION_S
    assert read_battery(run)["robot_s"] == pytest.approx(robot_s)  # the clock carried over the restart
    # One scoring set-up per trial, at the trial's position: the resumed run goes on with position 2, not 0 again.
    assert [line for line in emulator.received if line.startswith("RESET scoring_test")] == [
        "RESET scoring_test 0", "RESET scoring_test 1", "RESET scoring_test 2"]
