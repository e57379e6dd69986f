"""The imitq command line: bad input gets a clear message and a non-zero exit; figures from toy runs; and the rule that
the learner's core never imports the simulator."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from imitq.agent import setup_config
from imitq.cli import main
from imitq.experiment import ExperimentConfig, run_experiment
from imitq.figures import make_figures

sys.path.insert(0, str(Path(__file__).parent))
from test_imitq_toys import GridSoccerEnv, grid_spec  # noqa: E402

CORE = ["imitq", "imitq.features", "imitq.q", "imitq.replay", "imitq.agent", "imitq.envs", "imitq.experiment",
        "imitq.policy", "imitq.dataset", "imitq.figures", "imitq.atomic", "imitq.cli"]


def test_core_modules_do_not_import_the_simulator():
    code = (
        "import importlib, sys\n"
        f"for m in {CORE!r}: importlib.import_module(m)\n"
        "import imitq\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('mujoco', 'dm_control', 'tasks'))\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_cli_choices_are_the_agents():
    """The parser spells these tuples out (so it imports no numba); they must stay the agent's."""
    from imitq.agent import N_STEP_SCOPES
    from imitq.cli import build_parser
    from imitq.novelty import BONUS_MODES

    for cmd in ("train", "reproduce"):
        sub = next(a for a in build_parser()._actions if a.dest == "command").choices[cmd]
        assert tuple(next(a for a in sub._actions if a.dest == "n_step_scope").choices) == N_STEP_SCOPES
        assert tuple(next(a for a in sub._actions if a.dest == "count_bonus_mode").choices) == BONUS_MODES


# Each agent option of train and reproduce at a value other than its default, and the AgentConfig field it must set.
AGENT_ARGV = {
    "--teacher-margin": ("7.5", "teacher_margin", 7.5), "--margin-episodes": ("successes", "margin_episodes", "successes"),
    "--margin-form": ("gap", "margin_form", "gap"), "--timeout-terminal": (None, "timeout_terminal", True),
    "--pretrain-passes": ("3", "pretrain_passes", 3), "--memory-size": ("12", "memory_size", 12),
    "--n-step": ("4", "n_step", 4), "--n-step-weight": ("0.25", "n_step_weight", 0.25),
    "--n-step-scope": ("teacher", "n_step_scope", "teacher"), "--n-step-cut": (None, "n_step_cut", True),
    "--step-norm": ("l2", "step_norm", "l2"), "--no-state-features": (None, "shared_state_features", False),
    "--q-init": ("-12.5", "q_init", -12.5), "--eta": ("0.1", "eta", 0.1), "--epsilon": ("0.05", "epsilon", 0.05),
    "--epsilon-repeat": ("2.5", "epsilon_repeat", 2.5), "--epsilon-decay-trials": ("150", "epsilon_decay_trials", 150),
    "--count-bonus": ("20", "count_bonus", 20.0), "--count-bonus-mode": ("reward", "count_bonus_mode", "reward"),
}


@pytest.mark.parametrize("cmd", ["train", "reproduce"])
def test_every_agent_option_reaches_the_agent_config(cmd):
    from imitq.agent import AgentConfig
    from imitq.cli import _agent_overrides, _experiment_config, build_parser

    argv = [cmd] + (["--setup", "iv", "--gamma", "0.9"] if cmd == "train" else [])
    for flag, (value, _, _) in AGENT_ARGV.items():
        argv += [flag] if value is None else [flag, value]
    argv += ["--resolution", "6,4"]
    cfg = _experiment_config("iv", 1, 0, 50, None, agent=_agent_overrides(build_parser().parse_args(argv))).agent
    default = AgentConfig()
    for flag, (_, name, want) in AGENT_ARGV.items():
        assert getattr(default, name) != want, flag  # else the check below could not fail
        assert getattr(cfg, name) == want, flag
    assert cfg.features.resolutions == {1: 8, 2: 6, 3: 4}
    assert cfg.gamma == (0.9 if cmd == "train" else 0.98)  # reproduce's grid sets gamma itself
    args = build_parser().parse_args(argv + ["--greedy-scoring"])
    assert _experiment_config("iv", 1, 0, 50, None, greedy_scoring=args.greedy_scoring).greedy_scoring is True
    # and without the options, the setup's own values: the paper's
    bare = build_parser().parse_args([cmd] + (["--setup", "iv"] if cmd == "train" else []))
    assert _experiment_config("iv", 1, 0, 50, None, agent=_agent_overrides(bare)).agent == setup_config("iv")


@pytest.mark.parametrize("argv,match", [
    (["train", "--setup", "v"], "invalid choice"),
    (["train", "--setup", "i", "--trials", "-3"], "integer >= 0"),
    (["train", "--setup", "i", "--gamma", "1.5"], r"\(0, 1\]"),
    (["train", "--setup", "i", "--eta", "abc"], "expected a number"),
    (["train", "--setup", "iv", "--teacher-margin", "-1"], "finite number >= 0"),
    (["reproduce", "--teacher-margin", "inf"], "finite number >= 0"),
    (["train", "--setup", "iv", "--memory-size", "0"], "positive integer"),
    (["reproduce", "--n-step", "-2"], "positive integer"),
    (["train", "--setup", "iii", "--n-step", "5", "--n-step-weight", "1.5"], r"\[0, 1\]"),
    (["reproduce", "--n-step", "5", "--n-step-scope", "own"], "invalid choice"),
    (["train", "--setup", "iii", "--q-init", "nan"], "finite number"),
    (["reproduce", "--q-init", "big"], "expected a number"),
    (["train", "--setup", "iii", "--epsilon", "0.1", "--epsilon-repeat", "1"], r"a number > 1"),
    (["train", "--setup", "iii", "--count-bonus", "-1"], "finite number >= 0"),
    (["reproduce", "--count-bonus", "5", "--count-bonus-mode", "both"], "invalid choice"),
    (["train"], "--setup"),
    (["evaluate", "--policy", "x", "--episodes", "0"], "positive integer"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_arguments_exit_2(argv, match, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert __import__("re").search(match, capsys.readouterr().err)


def test_bad_inputs_give_clear_errors(tmp_path, capsys):
    assert main(["-q", "train", "--setup", "ii", "--trials", "1", "--out", str(tmp_path / "r")]) == 2
    assert "needs --teacher-data" in capsys.readouterr().err
    assert main(["-q", "evaluate", "--policy", str(tmp_path / "none.json")]) == 2
    assert "policy file not found" in capsys.readouterr().err
    assert main(["figures", str(tmp_path), "--out", str(tmp_path / "f")]) == 2
    assert "not a run folder" in capsys.readouterr().err
    (tmp_path / "t").mkdir()
    argv = ["-q", "train", "--setup", "iv", "--trials", "1", "--teacher-data", str(tmp_path / "t"),
            "--out", str(tmp_path / "r2")]
    assert main(argv) == 2
    assert "not a Minari dataset" in capsys.readouterr().err


def test_figures_and_report_from_runs(tmp_path):
    spec = grid_spec()
    dirs = []
    for setup in ("i", "iii"):
        for seed in (0, 1):
            d = tmp_path / f"{setup}_{seed}"
            cfg = ExperimentConfig(agent=setup_config(setup), trials=3, seed=seed)
            run_experiment(cfg, d, spec, train_env=GridSoccerEnv("training"), test_env=GridSoccerEnv("scoring"))
            dirs.append(d)
    out = tmp_path / "fig"
    assert main(["figures", *map(str, dirs), "--out", str(out)]) == 0
    paths = make_figures(dirs, out)
    assert (out / "fig2_success_rate.png").read_bytes()[:4] == b"\x89PNG"
    report = (out / "report.md").read_text()
    assert "| i | 0.98 | 2 | 3 |" in report and "| iii | 0.98 | 2 | 3 |" in report
    assert out / "summary.csv" in paths
