"""The benchmark scripts' command lines: a bad argument is one line naming it and exit 2 before anything runs, their
descriptions are whole sentences, and the figures they print are honest at small sizes (a ratio over no baseline goal,
the first reset's one-time cost, the order of baseline and measured runs)."""

from __future__ import annotations

import importlib.util
import os
import re
import stat
import sys
import textwrap
from pathlib import Path
from types import ModuleType, SimpleNamespace

import pytest

_ROOT = Path(__file__).resolve().parents[1]
_LOADED: dict[str, ModuleType] = {}


def bench(name: str) -> ModuleType:
    """`benchmarks/<name>.py` as a module (the folder is scripts, not a package), loaded once."""
    if name not in _LOADED:
        spec = importlib.util.spec_from_file_location(name, _ROOT / "benchmarks" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _LOADED[name] = module
    return _LOADED[name]


def _main(name: str):
    if name == "tasks.calibrate":
        from tasks import calibrate

        return calibrate.main
    if name == "tasks.hardware.cli":
        from tasks.hardware import cli

        return cli.main
    return bench(name).main


def _status(main, argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


BAD = [  # (script, argv, what the error line says)
    ("bench_closed_loop", ["--seeds", "10,-1"], "--seeds: expected a whole number in [0, 4294967295], got '-1'"),
    ("bench_perception", ["--fovy", "0"], "--fovy: camera intrinsics: fovy_deg must be in (0, 180)"),
    ("bench_perception", ["--fovy", "-5"], "--fovy: camera intrinsics: fovy_deg must be in (0, 180)"),
    ("bench_perception", ["--fovy", "200"], "--fovy: camera intrinsics: fovy_deg must be in (0, 180)"),
    ("bench_perception", ["--json", "/proc/x.json"], "--json /proc/x.json: no file can be written in /proc"),
    ("bench_perception", ["--json", "TMP"], "is a folder; give a file name"),
    ("bench_perception", ["--seed", "-1"], "--seed: expected a whole number in [0, 4294967295]"),
    ("bench_stress", ["--actions", "101"], "--actions must be at most 100 (tasks.soccer.TIME_LIMIT_MAX), got 101"),
    ("bench_learner", ["--episodes", "0"], "--episodes: expected a whole number >= 1"),
    ("bench_learner", ["--length", "0"], "--length: expected a whole number >= 1"),
    ("bench_learner", ["--repeats", "0"], "--repeats: expected a whole number >= 1"),
    ("bench_learner", ["--sim", "--out", "FILE"], "a file is in the way of this benchmark folder; choose another --out"),
    ("bench_learner", ["--sim", "--out", "/proc/nope"], "--out /proc/nope: cannot make this benchmark folder"),
    ("bench_rerun", ["--trials", "0"], "--trials: expected a whole number >= 1"),
    ("bench_rerun", ["--every", "0"], "--every: expected a whole number >= 1"),
    ("bench_rerun", ["--repeats", "0"], "--repeats: expected a whole number >= 1"),
    ("bench_rerun", ["--actions", "0"], "--actions: expected a whole number >= 1"),
    ("bench_gait_timestep", ["--n", "0"], "--n: expected a whole number >= 1"),
    ("bench_gait_timestep", ["--dt", "-0.005"], "--dt: expected a number in [0.0002, 0.02]"),
    ("bench_gait_timestep", ["--dt", "nan"], "--dt: expected a number in [0.0002, 0.02]"),
    ("bench_gait_timestep", ["--dt", "0"], "--dt: expected a number in [0.0002, 0.02]"),
    ("bench_gait_timestep", ["--dt", "10"], "--dt: expected a number in [0.0002, 0.02]"),
    ("diag_teacher_replay", ["--teacher-data", "x", "--train-episodes", "-1"], "--train-episodes: expected a whole "
                                                                                "number >= 1"),
    ("diag_teacher_replay", ["--teacher-data", "x", "--train-episodes", "0"], "--train-episodes: expected a whole"),
    ("diag_teacher_replay", ["--teacher-data", "x", "--etas", "-1"], "--etas: eta must be a number in (0, 1]"),
    ("diag_teacher_replay", ["--teacher-data", "x", "--gammas", "5"], "--gammas: gamma must be a number in (0, 1]"),
    ("bench_hw_calibrate", ["--speedup", "0"], "--speedup: expected a positive number"),
    ("bench_hw_calibrate", ["--seeds", "-1"], "--seeds: expected a whole number in [0, 4294967295]"),
    ("bench_hw_calibrate", ["--marker-size", "0.5"], "--marker-size: expected a number in [0.02, 0.3]"),
    ("bench_hw_camera_chain", ["--speedup", "-1"], "--speedup: expected a positive number"),
    ("bench_hw_camera_chain", ["--overhead-size", "0x0"], "--overhead-size: expected WIDTHxHEIGHT"),
    ("bench_hw_camera_chain", ["--positions", "0"], "--positions: expected a whole number >= 1"),
    ("bench_hw_camera_chain", ["--positions", "-2"], "--positions: expected a whole number >= 1"),
    ("bench_hw_camera_chain", ["--positions", "11"], "--positions: expected a whole number in [1, 10]"),
    ("bench_hw_head_camera", ["--speedup", "0"], "--speedup: expected a positive number"),
    ("bench_hw_odometry", ["--speedup", "-1"], "--speedup: expected a positive number"),
    ("bench_hw_odometry", ["--seed", "-1"], "--seed: expected a whole number in [0, 4294967295]"),
    ("bench_ready", ["--seeds", "-1"], "--seeds: expected a whole number in [0, 4294967295]"),
    ("bench_transfer", ["--seed", "-1"], "--seed: expected a whole number in [0, 4294967295]"),
    ("diag_greedy_loops", ["--seed", "-5"], "--seed: expected a whole number in [0, 4294967295]"),
    ("tasks.calibrate", ["--seed", "-1"], "--seed: expected a whole number in [0, 4294967295]"),
    ("tasks.calibrate", ["--n", "1", "--sequence", "1", "--timestep", "10"], "--timestep: expected a number in [0.0001, 0.02]"),
    ("tasks.calibrate", ["--timestep", "inf"], "--timestep: expected a number in [0.0001, 0.02]"),
    # coarser, the table had printed diverged physics (a turn moving the robot 291 m at 0.07 s), exit 0
    ("tasks.calibrate", ["--timestep", "0.05"], "--timestep: expected a number in [0.0001, 0.02]"),
    ("bench_gait_timestep", ["--dt", "0.0001"], "--dt: expected a number in [0.0002, 0.02]"),
    # seeds whose derived seeds (seed + 1, 1000 * seed + k) leave the tasks' 32 bits had ended in numpy's traceback
    ("bench_stress", ["--seed", "4294967295"], "--seed: expected a whole number in [0, 4294967294]"),
    ("bench_stress", ["--seed", "-1"], "--seed: expected a whole number in [0, 4294967294]"),
    ("bench_ready", ["--seeds", "4294967295", "--starts", "1"], "--seeds: start k of seed s is drawn with seed 1000"),
    ("bench_closed_loop", ["--seeds", "4294967295", "--task", "training", "--episodes", "1"],
     "--seeds: training situation k of seed s is drawn with seed 1000 * s + k"),
    ("bench_rerun", ["--seed", "4294967295"], "--seed: episode k is reset with seed 1000 * seed + k"),
    ("bench_hw_calibrate", ["--repeats", "1"], "--repeats: expected a whole number >= 2"),  # it printed sd nan
    ("tasks.hardware.cli", ["markers", "--out", "TMP", "--robot-size", "5"], "--robot-size: expected a number in "
                                                                             "[0.02, 0.3]"),
    ("tasks.hardware.cli", ["markers", "--out", "TMP", "--robot-size", "0.001"], "--robot-size: expected a number in"),
]


@pytest.mark.parametrize(("script", "argv", "match"), BAD, ids=[f"{s} {' '.join(a)}" for s, a, _ in BAD])
def test_a_bad_argument_is_one_line_and_exit_2(script, argv, match, tmp_path, capsys):
    file = tmp_path / "a-file"
    file.write_text("mine")
    argv = [str(tmp_path) if a == "TMP" else str(file) if a == "FILE" else a for a in argv]
    assert _status(_main(script), argv) == 2
    captured = capsys.readouterr()
    err = [line for line in captured.err.splitlines() if line.strip()]
    assert "Traceback" not in captured.err and err, captured.err
    assert match in err[-1], err
    errors = [line for line in err if "error" in line or ": --" in line]  # argparse's usage lines come before it
    assert errors == [err[-1]], err
    assert file.read_text() == "mine" and [p.name for p in tmp_path.iterdir()] == ["a-file"]  # nothing written


def _teacher(path: Path, episodes: int) -> str:
    import numpy as np

    from imitq.dataset import save_teacher_dataset
    from imitq.replay import Episode

    rng = np.random.default_rng(0)
    save_teacher_dataset(path, [Episode(rng.normal(size=(3, 27)), np.zeros(2, int), -np.ones(2), True,
                                        source="teacher", outcome="success") for _ in range(episodes)],
                         info={"teacher": "scripted"})
    return str(path)


def test_the_ridge_fit_needs_a_held_out_episode_before_any_replay(tmp_path, capsys, monkeypatch):
    teacher = _teacher(tmp_path / "teacher", 3)
    module = bench("diag_teacher_replay")
    monkeypatch.setattr(module, "run_rule", lambda *a, **k: pytest.fail("replayed before the arguments were checked"))
    with pytest.raises(SystemExit) as exc:
        module.main(["--teacher-data", teacher, "--train-episodes", "3"])
    assert exc.value.code == 2
    assert "--train-episodes: expected at most 2 (the dataset's 3 episodes less one held out), got 3" in \
        capsys.readouterr().err.strip().splitlines()[-1]


def test_the_ridge_fit_counts_its_training_and_held_out_episodes(tmp_path, capsys):
    teacher = _teacher(tmp_path / "teacher", 3)
    bench("diag_teacher_replay").main(["--teacher-data", teacher, "--gammas", "1", "--rules", "q",
                                       "--train-episodes", "1"])
    assert "of the 1 training episodes' states and" in (out := capsys.readouterr().out)
    assert "of the 2 held-out episodes' states" in out


def test_sweep_names_gamma_for_a_bad_gamma(tmp_path, capsys):
    from tests.conftest import experiment_script

    with pytest.raises(SystemExit) as exc:
        experiment_script("sweep").main(["--teacher-data", str(tmp_path), "--out", str(tmp_path / "o"), "--gamma", "5"])
    assert exc.value.code == 2
    assert "argument --gamma: gamma must be a number in (0, 1], got 5.0" in capsys.readouterr().err.splitlines()[-1]


SCRIPTS = sorted(p.stem for p in (_ROOT / "benchmarks").glob("*.py"))


@pytest.mark.parametrize("script", SCRIPTS)
def test_the_help_gives_the_first_paragraph_whole(script, capsys):
    source = (_ROOT / "benchmarks" / f"{script}.py").read_text()
    assert "__doc__" in source, "a benchmark's --help describes it with its docstring"
    with pytest.raises(SystemExit):
        bench(script).main(["--help"])
    words = " ".join(capsys.readouterr().out.split())
    first = " ".join(bench(script).__doc__.split("\n\n")[0].split())
    assert first in words  # not cut at the docstring's first line break


def test_the_gait_benchmark_speed_runs_at_its_longest_timestep():
    from tasks.calibrate import MAX_TIMESTEP

    figures = bench("bench_gait_timestep").speed(MAX_TIMESTEP, seconds=1.0)
    assert all(v > 0 for v in figures.values())


def test_a_run_folder_under_the_learner_benchmark_honours_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        run_dir = bench("bench_learner").new_run_dir(tmp_path)
    finally:
        os.umask(old)
    assert run_dir.parent == tmp_path and run_dir.name.startswith("bench-iv-")
    assert stat.S_IMODE(run_dir.stat().st_mode) == 0o755


def test_the_closed_loop_benchmark_runs_one_episode_per_env(capsys):
    assert bench("bench_closed_loop").main(["--task", "training", "--episodes", "1", "--seeds", "10",
                                            "--conditions", "ground_truth,camera"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"camera: per macro action [\d.]+ ms = .*\(episodes only: no reset timed", out), out
    assert "ratio render / filter step" in out


def test_the_ready_benchmark_leaves_each_envs_first_reset_out_of_its_timing(monkeypatch, capsys):
    module = bench("bench_ready")
    real = module._reset
    seen: set[int] = set()

    def reset(env, seed: int, start: int) -> float:
        real(env, seed, start)
        first = id(env) not in seen
        seen.add(id(env))
        return 1000.0 if first else 0.01  # a first reset's one-time setup, as measured, dwarfs the others

    monkeypatch.setattr(module, "_reset", reset)
    assert module.main(["--seeds", "10", "--starts", "1"]) == 0
    assert "wall per reset: 10 ms with the ready phase, 10 ms with the pose given (1.0x)" in capsys.readouterr().out


@pytest.mark.parametrize(("script", "line"), [
    ("bench_hw_camera_chain", "ratio chain/ground truth: goals n/a (1 against 0)"),
    ("bench_hw_head_camera", "ratio lines/posts only: goals n/a (1 against 0)"),
])
def test_a_goals_ratio_over_no_baseline_goal_is_not_a_number(script, line, monkeypatch, capsys):
    module = bench(script)
    figures = {"episodes": 1, "s_per_goal": 100.0, "err_median_m": 0.1, "err_p95_m": 0.2, "wall_s": 1.0,
               "perceive_requests": 0, "outcomes": [], "seen_goals": 0, "pos_median_cm": 1.0, "pos_p90_cm": 2.0,
               "head_median_deg": 1.0, "head_p90_deg": 2.0, "not_started": 0, "ready_turns": 0.0, "misses": [],
               "sim_outcomes": []}

    def run(*args, **kwargs):
        baseline = kwargs.get("cameras") is False or (args and args[0] == "posts_only")
        return {**figures, "condition": args[0] if args else "", "goals": 0 if baseline else 1}

    monkeypatch.setattr(module, "run", run)
    module.main(["--positions", "1"])
    assert line in capsys.readouterr().out


def test_the_experiment_overhead_warms_up_and_alternates_its_order(monkeypatch, tmp_path, capsys):
    import imitq.experiment

    module = bench("bench_rerun")
    order: list[str] = []

    def run_experiment(cfg, run_dir, spec, callbacks=()):
        order.append(("rec" if callbacks else "base") + (" warm" if "warm" in str(run_dir) else ""))

    monkeypatch.setattr(imitq.experiment, "run_experiment", run_experiment)
    monkeypatch.setattr(module, "make_recorder", lambda *a, **k: object())
    args = SimpleNamespace(repeats=3, trials=1, seed=0, actions=2, every=10)
    module.bench_experiment(args, tmp_path)
    assert order == ["rec warm", "base", "rec", "rec", "base", "base", "rec"]
    assert "after a warm-up" in capsys.readouterr().out


def test_the_rerun_docstring_gives_the_default_repeats():
    module = bench("bench_rerun")
    parser_default = re.search(r'"--repeats", type=[^,]+, default=(\d+)', (_ROOT / "benchmarks" / "bench_rerun.py")
                               .read_text()).group(1)
    assert f"[--repeats {parser_default}]" in textwrap.dedent(module.__doc__)


def test_the_teacher_replay_diagnosis_can_leave_out_the_shared_state_features(monkeypatch):
    """The README cites the replay without the state-only features all actions share: the flag must reach the Q."""
    import numpy as np

    from imitq.cli_world import soccer_state_spec
    from imitq.replay import Episode

    diag = bench("diag_teacher_replay")
    monkeypatch.setattr(diag, "CHECKPOINTS", (1, 2))
    rng = np.random.default_rng(0)
    spec = soccer_state_spec()
    lo, hi = np.asarray(spec.low), np.asarray(spec.high)
    episodes = [Episode(rng.uniform(lo, hi, (4, spec.dim)), rng.integers(0, 4, 3), np.array([-1.0, -1.0, 999.0]), True,
                        source="teacher", outcome="success") for _ in range(3)]
    built = []
    real = diag.build_q
    monkeypatch.setattr(diag, "build_q", lambda s, cfg: built.append(cfg.shared_state_features) or real(s, cfg))
    shared = diag.run_rule("q", 0.99, episodes, spec)
    alone = diag.run_rule("q", 0.99, episodes, spec, shared=False)
    assert built == [True, False] and shared != alone


def test_the_variation_primitives_benchmark_prints_every_case_against_nominal(capsys):
    """The figures the robot README and tasks.variation cite: one row per case, each cell with its ratio."""
    module = bench("bench_primitives_variation")
    assert module.main([]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 + len(module.CASES)
    assert lines[1].startswith("nominal") and lines[1].count("(1.00x)") == 4


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
