"""The imitq command line: bad input gets a clear message and a non-zero exit; figures from toy runs; and the rule that
the learner's core never imports the simulator."""

from __future__ import annotations

import os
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

CORE = ["imitq", "imitq.declare", "imitq.config", "imitq.flags", "imitq.presets", "imitq.callbacks", "imitq.features",
        "imitq.q", "imitq.replay", "imitq.agent", "imitq.envs", "imitq.experiment", "imitq.teaching", "imitq.reproduce",
        "imitq.cli_world", "imitq.policy", "imitq.dataset", "imitq.figures", "imitq.atomic", "imitq.words", "imitq.cli"]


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


def test_building_the_parser_imports_no_numba():
    code = ("import sys\nfrom imitq.cli import build_parser\nbuild_parser()\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'mujoco', 'dm_control', 'tasks'))\n"
            "print(bad)\nsys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def _sub(cmd: str):
    from imitq.cli import build_parser

    return next(a for a in build_parser()._actions if a.dest == "command").choices[cmd]


# the protocol options of `train` (not learner options); everything else it takes must be an AgentConfig field
TRAIN_PROTOCOL = {"help", "trials", "seed", "out", "teacher_data", "window", "resume", "robot", "rerun", "rerun_every",
                  "rerun_episodes", "preset", "perception", "variation", "start_pose", "tracker", "odometry", "gait"}


def test_the_cli_exposes_every_agent_config_field_and_nothing_else():
    from imitq.config import AgentConfig
    from imitq.declare import leaf_fields
    from imitq.flags import DEST_PREFIX

    paths = {p for p, _ in leaf_fields(AgentConfig)}
    train = _sub("train")
    learner = {a.dest[len(DEST_PREFIX):].replace("__", ".") for a in train._actions if a.dest.startswith(DEST_PREFIX)}
    assert learner == paths
    assert {a.dest for a in train._actions if not a.dest.startswith(DEST_PREFIX)} == TRAIN_PROTOCOL
    rep = _sub("reproduce")
    rep_learner = {a.dest[len(DEST_PREFIX):].replace("__", ".") for a in rep._actions if a.dest.startswith(DEST_PREFIX)}
    assert rep_learner == paths - {"setup", "gamma"}  # the grid sets those two


def test_every_option_is_declared_with_help_and_checked_in_one_place():
    from imitq.config import AgentConfig
    from imitq.declare import leaf_fields

    for path, f in leaf_fields(AgentConfig):
        assert f.metadata.get("help"), path  # the flag's help text comes from the field
    with pytest.raises(ValueError, match=r"resolution_3d must be a whole number in \[1, 30\], got 0"):
        AgentConfig(features=__import__("imitq.features").features.FeatureConfig(resolution_3d=0))
    with pytest.raises(ValueError, match=r"eta must be a number in \(0, 1\], got -1"):
        setup_config("iv", eta=-1.0)


# A value other than the default for every AgentConfig field, and the flags that set it.
AGENT_ARGV = {
    "setup": (["--setup", "iii"], "iii"), "gamma": (["--gamma", "0.9"], 0.9), "eta": (["--eta", "0.1"], 0.1),
    "epsilon": (["--epsilon", "0.05"], 0.05),
    "symmetry": (["--no-symmetry"], False), "shared_state_features": (["--no-shared-state-features"], False),
    "features.subset_sizes": (["--subset-sizes", "1,2,3"], (1, 2, 3)),  # every size, so each resolution counts
    "features.resolution_1d": (["--resolution-1d", "4"], 4), "features.resolution_2d": (["--resolution-2d", "6"], 6),
    "features.resolution_3d": (["--resolution-3d", "4"], 4),
}


def test_every_flag_reaches_the_agent_config():
    from imitq.cli import agent_from_args, build_parser
    from imitq.config import AgentConfig
    from imitq.declare import leaf_fields

    assert set(AGENT_ARGV) == {p for p, _ in leaf_fields(AgentConfig)}  # a new field needs a line here
    argv = ["train"] + [x for flags, _ in AGENT_ARGV.values() for x in flags]
    cfg = agent_from_args(build_parser().parse_args(argv))
    default = AgentConfig()
    for path, (_, want) in AGENT_ARGV.items():
        obj, d = cfg, default
        for part in path.split("."):
            obj, d = getattr(obj, part), getattr(d, part)
        assert d != want, path  # else the check below could not fail
        assert obj == want, path
    # and without the flags, the preset's (the paper's) values
    assert agent_from_args(build_parser().parse_args(["train", "--setup", "iv"])) == setup_config("iv")


@pytest.mark.parametrize("argv,match", [
    (["train", "--setup", "v"], "setup must be one of i, ii, iii, iv, got 'v'"),
    (["train", "--setup", "i", "--trials", "-3"], "whole number >= 0"),
    (["train", "--setup", "i", "--gamma", "1.5"], r"gamma must be a number in \(0, 1\]"),
    (["train", "--setup", "i", "--gamma", "nan"], r"gamma must be a number in \(0, 1\]"),
    (["train", "--setup", "i", "--eta", "abc"], "--eta expects a number"),
    (["train", "--setup", "i", "--eta", "0"], r"eta must be a number in \(0, 1\]"),
    (["train", "--setup", "i", "--epsilon", "-0.1"], r"epsilon must be a number in \[0, 1\]"),
    (["reproduce", "--step-norm", "l2"], "unrecognized arguments: --step-norm"),
    (["reproduce", "--resolution-2d", "0"], r"features.resolution_2d must be a whole number in \[1, 100\], got 0"),
    # a table of (e+1)^2 weights per feature, and a window's history, that no memory holds
    (["train", "--setup", "i", "--resolution-2d", "100000"], r"features.resolution_2d must be a whole number in \[1, 100\]"),
    (["train", "--setup", "i", "--resolution-3d", "31"], r"features.resolution_3d must be a whole number in \[1, 30\]"),
    (["train", "--setup", "i", "--window", "99999999999"], "argument --window: expected a whole number <= 10000"),
    (["reproduce", "--subset-sizes", "2,x"], "--subset-sizes expects whole numbers separated by commas"),
    # each size is checked where the flag is read, so the message names the flag
    (["train", "--setup", "i", "--subset-sizes", "2,9"],
     r"argument --subset-sizes: features.subset_sizes must be one or more different whole numbers in \[1, 3\], got \(2, 9\)"),
    (["reproduce", "--subset-sizes", "0"], r"argument --subset-sizes: .* in \[1, 3\], got \(0,\)"),
    (["train", "--setup", "i", "--subset-sizes", "2,2"], r"different whole numbers in \[1, 3\], got \(2, 2\)"),
    (["train", "--setup", "i", "--preset", "dqfd"], "invalid choice"),
    (["reproduce", "--gamma", "0.9"], "unrecognized arguments: --gamma 0.9"),  # the grid sets gamma (--gammas)
    # Fig. 3's discounts are read as --gamma is, before the teacher is recorded or any folder made
    (["reproduce", "--gammas", "0.97", "1.5"], r"argument --gammas: gamma must be a number in \(0, 1\], got 1.5"),
    (["reproduce", "--gammas", "x"], "argument --gammas: gamma expects a number, got 'x'"),
    # a prefix is not its flag: `--teacher` (teach's) is not `--teacher-data`, `--trial` not `--trials`
    (["train", "--setup", "i", "--trials", "1", "--teacher", "keyboard"], "unrecognized arguments: --teacher keyboard"),
    (["train", "--setup", "i", "--trial", "1"], "unrecognized arguments: --trial 1"),
    (["evaluate", "--policy", "handcoded", "--ep", "1"], "unrecognized arguments: --ep 1"),
    (["evaluate", "--pol", "handcoded"], "the following arguments are required: --policy"),
    (["--qui", "evaluate", "--policy", "handcoded"], "unrecognized arguments: --qui"),
    (["evaluate", "--policy", "x", "--episodes", "0"], "whole number >= 1"),
    (["teach", "--seed", "-1"], r"argument --seed: expected a whole number in \[0, 4294967295\], got '-1'"),
    (["train", "--setup", "i", "--seed", "-1"], r"argument --seed: expected a whole number in \[0, 4294967295\], got '-1'"),
    (["evaluate", "--policy", "handcoded", "--seed", "-1"], r"argument --seed: expected a whole number in \[0, 4294967295\]"),
    (["evaluate", "--policy", "handcoded", "--seed", str(2**32)], r"--seed: expected a whole number in \[0, 4294967295\]"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_arguments_exit_2(argv, match, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert __import__("re").search(match, err), err
    assert "Traceback" not in err
    # one line, from the subcommand's parser, whose --help lists the flags it takes (not argparse's usage block)
    prog = f"imitq {argv[0]}" if argv[0] in ("train", "teach", "evaluate", "reproduce") else "imitq"
    assert err.count("\n") == 1 and err.startswith(f"{prog}: error: ") and err.endswith(f" (see {prog} --help)\n"), err


def test_no_parser_of_the_command_line_takes_a_prefix_for_a_flag():
    """A subcommand's parser is a parser of its own: the top-level parser's allow_abbrev does not reach it."""
    from imitq.cli import build_parser

    top = build_parser()
    subs = next(a for a in top._actions if a.dest == "command").choices
    assert not top.allow_abbrev
    assert [name for name, p in subs.items() if p.allow_abbrev] == []


def test_train_without_setup_and_bad_combinations_exit_2(capsys):
    assert main(["-q", "train"]) == 2
    assert "train needs --setup" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["evaluate", "--policy", "handcoded", "--rerun-every", "2"], "--rerun-every sets how often the --rerun recording"),
    (["evaluate", "--policy", "handcoded", "--out", "OUT"], "--out is the folder of evaluate's --rerun recordings"),
    (["train", "--setup", "i", "--out", "OUT", "--rerun-episodes", "scoring"], "--rerun-episodes sets which episodes"),
    (["teach", "--out", "OUT", "--rerun-every", "10"], "--rerun-every sets"),  # the default's value, given: refused too
    (["reproduce", "--gamma-seeds", "2", "--gammas", "--out", "OUT"],
     "--gamma-seeds sizes the setup iv runs at --gammas other than Fig. 2's 0.98, and this grid has none"),
    (["reproduce", "--quick", "--gamma-trials", "2", "--out", "OUT"], "--gamma-trials sizes the setup iv runs"),
    (["reproduce", "--gammas", "0.98", "--gamma-seeds", "2", "--out", "OUT"], "--gamma-seeds sizes"),  # Fig. 2's own
    (["reproduce", "--teacher-data", "OUT", "--teacher-episodes", "3", "--out", "OUT"],
     "--teacher-episodes sizes the teacher the grid records: with --teacher-data it records none"),
    (["reproduce", "--backend", "ray", "--jobs", "2", "--out", "OUT"], "--jobs is the local pool's number of processes"),
    (["evaluate", "--policy", "handcoded", "--out", "OUT", "--rerun", "/tmp/e.rrd"],  # --out had been ignored
     "--out is the folder of evaluate's relative --rerun paths, and --rerun /tmp/e.rrd names no file in it"),
    (["evaluate", "--policy", "handcoded", "--out", "OUT", "--rerun", "serve"], "--out is the folder of evaluate's"),
    (["teach", "--out", "OUT", "--rerun", "t.rrd", "--rerun-episodes", "scoring"],  # it had drawn nothing, exit 0
     "--rerun-episodes scoring would draw no episode: imitq teach's are all training ones to the recording"),
    (["evaluate", "--policy", "handcoded", "--task", "training", "--out", "OUT", "--rerun", "e.rrd",
      "--rerun-episodes", "training"],
     "--rerun-episodes training would draw no episode: imitq evaluate's are all scoring ones to the recording"),
    # the grid's last seed past 32 bits: refused after its folder was made, naming no flag
    (["reproduce", "--quick", "--setups", "i", "--first-seed", "4294967295", "--seeds", "2", "--out", "OUT"],
     "--first-seed 4294967295 with --seeds 2 reaches seed 4294967296; the last may be at most 4294967295"),
    # a grid of setups i and iii records and reads no teacher: the flags had been ignored without a word
    (["reproduce", "--quick", "--setups", "i", "iii", "--gammas", "--teacher-episodes", "3", "--out", "OUT"],
     "--teacher-episodes: no run of this grid learns from a teacher (setups ii and iv do); leave it out"),
    (["reproduce", "--setups", "iii", "--gammas", "--teacher-data", "OUT", "--out", "OUT"],
     "--teacher-data: no run of this grid learns from a teacher"),
    (["train", "--setup", "iii", "--teacher-data", "OUT", "--out", "OUT"],
     "--teacher-data: setup iii learns from no teacher (setups ii and iv do); leave it out"),
])
def test_a_flag_nothing_would_read_is_refused_in_one_line(tmp_path, capsys, argv, message):
    """A flag given where the command ignores it: one line, exit 2, before anything runs or is written."""
    out = tmp_path / "out"
    assert main(["-q", *[str(out) if a == "OUT" else a for a in argv]]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"imitq: error: {message}") and err.count("\n") == 1, err
    assert not out.exists()


def test_the_flags_that_size_fig3_and_the_recording_are_read_where_they_apply():
    from imitq.cli import build_parser, reproduce_grid
    from imitq.reproduce import grid_jobs

    grid = reproduce_grid(build_parser().parse_args(["reproduce", "--setups", "iv", "--gammas", "0.98", "0.97",
                                                     "--seeds", "1", "--trials", "2", "--gamma-trials", "1"]))
    jobs = grid_jobs(Path("out"), {}, "teacher", **grid)
    assert [(j["config"]["agent"]["gamma"], j["config"]["trials"]) for j in jobs] == [(0.98, 2), (0.97, 1)]


def test_train_help_names_setup_as_required_not_a_default(capsys):
    """`train` refuses to run without --setup, so its help must not offer a default for it."""
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "iv + own-episode replay with the memory starting as the teacher episodes (required)" in text, text
    assert "(default i)" not in text


def test_a_file_in_the_way_of_an_output_folder_is_one_line_and_loses_nothing(tmp_path, capsys):
    """--out under a file (a typo'd path): refused in one line before any episode, for teach before recording."""
    precious = tmp_path / "notes.txt"
    precious.write_text("mine")
    for argv in (["-q", "teach", "--episodes", "1", "--out", str(precious / "teacher")],
                 ["-q", "train", "--setup", "i", "--trials", "1", "--out", str(precious / "run")],
                 ["-q", "reproduce", "--quick", "--setups", "i", "--trials", "1", "--jobs", "1",
                  "--out", str(precious)],
                 ["-q", "reproduce", "--quick", "--setups", "i", "--trials", "1", "--jobs", "1",
                  "--out", str(precious / "grid")]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("imitq: error: ") and err.count("\n") == 1 and str(precious) in err, (argv, err)
        assert precious.read_text() == "mine"


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs procfs, which refuses new entries even to root")
def test_an_output_the_system_refuses_is_one_line_before_any_episode(tmp_path, capsys):
    """--out or --rerun where no folder can be made (here procfs; for a user, a folder without write permission or
    a read-only disk): one line naming the path and the reason, exit 2, before any episode is played."""
    runs = tmp_path / "runs"
    for argv in (["-q", "teach", "--episodes", "1", "--out", "/proc/teacher"],
                 ["-q", "train", "--setup", "i", "--trials", "1", "--out", "/proc/run"],
                 ["-q", "reproduce", "--quick", "--setups", "i", "--trials", "1", "--jobs", "1", "--out", "/proc/g"],
                 ["-q", "train", "--setup", "i", "--trials", "1", "--out", str(runs), "--rerun", "/proc/r.rrd"],
                 ["-q", "evaluate", "--policy", "handcoded", "--episodes", "1", "--rerun", "/proc/r.rrd"]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("imitq: error: ") and err.count("\n") == 1 and "/proc" in err, (argv, err)
        assert "No such file or directory" in err, err
    assert not (runs / "metrics.csv").exists()  # refused before its first trial


def test_a_write_the_system_refuses_mid_run_is_one_line_with_the_resume_hint(tmp_path, capsys, monkeypatch):
    """A disk that fills during a run: one line naming the file, exit 1, and how to go on; the files written before
    are whole (the writes are atomic)."""
    import errno

    from robosapien_io import atomic as shared

    def full(tmp, path):
        tmp.unlink()
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(shared, "_commit", full)
    assert main(["-q", "train", "--setup", "i", "--trials", "1", "--out", str(tmp_path / "run")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"imitq: error: {tmp_path / 'run'}"), err
    assert "No space left on device (the run resumes with --resume)" in err, err
    assert not [p for p in (tmp_path / "run").iterdir() if p.name.endswith(".tmp") or ".tmp." in p.name]

    def vanished(tmp, path):  # not a refusal of the file system: a bug, which keeps its traceback
        tmp.unlink()
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), str(path))

    monkeypatch.setattr(shared, "_commit", vanished)
    with pytest.raises(FileNotFoundError):
        main(["-q", "train", "--setup", "i", "--trials", "1", "--out", str(tmp_path / "run2")])


def test_bad_inputs_give_clear_errors(tmp_path, capsys):
    assert main(["-q", "train", "--setup", "ii", "--trials", "1", "--out", str(tmp_path / "r")]) == 2
    assert "needs --teacher-data" in capsys.readouterr().err
    assert main(["-q", "evaluate", "--policy", str(tmp_path / "none.json")]) == 2
    assert "policy file not found" in capsys.readouterr().err
    assert main(["-q", "evaluate", "--policy", "hand-coded"]) == 2  # a typo of the behaviour's name
    assert "policy file not found: hand-coded.json" in (err := capsys.readouterr().err) and "or 'handcoded')" in err
    assert main(["figures", str(tmp_path), "--out", str(tmp_path / "f")]) == 2
    assert "not a run folder" in capsys.readouterr().err
    (tmp_path / "t").mkdir()
    argv = ["-q", "train", "--setup", "iv", "--trials", "1", "--teacher-data", str(tmp_path / "t"),
            "--out", str(tmp_path / "r2")]
    assert main(argv) == 2
    assert "not a Minari dataset" in capsys.readouterr().err
    # reproduce reads the dataset before any run: setup i, which needs no teacher, must not run first for minutes
    out = tmp_path / "grid"
    assert main(["-q", "reproduce", "--quick", "--jobs", "1", "--teacher-data", str(tmp_path / "t"),
                 "--out", str(out)]) == 2
    assert "imitq: error: --teacher-data: " in capsys.readouterr().err
    assert not out.exists()
    precious = tmp_path / "notes.txt"  # teach checks --out before recording, and never replaces what is not a dataset
    precious.write_text("mine")
    assert main(["-q", "teach", "--episodes", "1", "--out", str(precious)]) == 2
    assert "imitq: error: --out: " in capsys.readouterr().err and precious.read_text() == "mine"
    assert main(["-q", "train", "--setup", "i", "--trials", "1", "--out", str(precious)]) == 2
    assert "is a file, not a run folder" in capsys.readouterr().err and precious.read_text() == "mine"
    # a policy trained on another state (the toy's 9 variables) is refused before any episode
    from imitq.agent import setup_config
    from imitq.experiment import ExperimentConfig, run_experiment

    run_experiment(ExperimentConfig(agent=setup_config("i"), trials=0), tmp_path / "toy", grid_spec(),
                   train_env=GridSoccerEnv("training"), test_env=GridSoccerEnv("scoring"))
    assert main(["-q", "evaluate", "--policy", str(tmp_path / "toy"), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "trained on a state of 9 variables" in err and "the soccer world's has 27" in err, err


def test_a_start_with_bad_teacher_data_writes_nothing_and_the_corrected_command_runs(tmp_path, capsys):
    """The wrong --teacher-data: one line, and no run folder, whose config.json would make the corrected command's
    --resume refuse it ("the configuration differs in teacher_data")."""
    import numpy as np

    from imitq.dataset import save_teacher_dataset
    from imitq.replay import Episode

    teacher = tmp_path / "teacher"
    save_teacher_dataset(teacher, [Episode(np.zeros((2, 27)), np.zeros(1, int), -np.ones(1), True, source="teacher",
                                           outcome="success")], info={"teacher": "scripted"})
    run = tmp_path / "run"
    argv = ["-q", "train", "--setup", "iv", "--trials", "0", "--out", str(run), "--rerun", "run.rrd"]
    assert main([*argv, "--teacher-data", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert err == f"imitq: error: --teacher-data: teacher dataset not found: {tmp_path / 'nope'}\n", err
    assert not run.exists()
    assert main([*argv, "--teacher-data", str(teacher), "--resume"]) == 0, capsys.readouterr().err
    assert (run / "summary.json").is_file()


def test_a_finished_run_is_not_restarted_and_the_message_names_the_flags(tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["-q", "train", "--setup", "i", "--trials", "0", "--out", str(run)]
    assert main(argv) == 0
    capsys.readouterr()
    assert main(argv) == 2
    assert capsys.readouterr().err == f"imitq: error: {run} already holds a run; pass --resume or choose another --out\n"
    with pytest.raises(FileExistsError, match="already holds a run; pass resume=True or choose a new folder"):
        run_experiment(ExperimentConfig(agent=setup_config("i"), trials=0), run, grid_spec(),
                       train_env=GridSoccerEnv("training"), test_env=GridSoccerEnv("scoring"))


def test_a_run_is_not_written_into_a_teacher_dataset(tmp_path, capsys):
    """`--out` naming the teacher's folder by mistake: a later `imitq teach --out` there would replace the run too."""
    import numpy as np

    from imitq.dataset import save_teacher_dataset
    from imitq.replay import Episode

    teacher = tmp_path / "teacher"
    save_teacher_dataset(teacher, [Episode(np.zeros((2, 27)), np.zeros(1, int), -np.ones(1), True, source="teacher",
                                           outcome="success")], info={"teacher": "scripted"})
    before = sorted(p.name for p in teacher.iterdir())
    # A --rerun recording would be written into the folder first, so that it no longer held a dataset alone.
    for argv in (["train", "--setup", "i", "--trials", "0"], ["train", "--setup", "i", "--trials", "0", "--rerun", "r.rrd"],
                 ["reproduce", "--quick", "--setups", "i", "--jobs", "1"]):
        assert main(["-q", *argv, "--out", str(teacher)]) == 2
        assert f"imitq: error: {teacher} holds a teacher dataset (imitq teach)" in capsys.readouterr().err
    assert sorted(p.name for p in teacher.iterdir()) == before


def test_teach_never_replaces_a_folder_that_holds_more_than_a_dataset(tmp_path, capsys):
    """`--out logs` where logs holds a dataset folder (logs/teacher/data, the previous layout) beside a run: the
    dataset was found, so logs was replaced whole, the run with it."""
    import shutil

    import numpy as np

    from imitq.dataset import save_teacher_dataset
    from imitq.replay import Episode

    made = save_teacher_dataset(tmp_path / "t", [Episode(np.zeros((2, 27)), np.zeros(1, int), -np.ones(1), True,
                                                         source="teacher", outcome="success")],
                                info={"teacher": "scripted"})
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.move(str(next(made.glob("*/*"))), logs / "teacher")  # logs/teacher/data/metadata.json
    (logs / "run").mkdir()
    (logs / "run" / "metrics.csv").write_text("trial\n")
    assert main(["-q", "teach", "--episodes", "1", "--out", str(logs)]) == 2
    assert f"imitq: error: --out: {logs} holds more than a teacher dataset: not replaced" in capsys.readouterr().err
    assert (logs / "run" / "metrics.csv").read_text() == "trial\n"


def test_a_run_without_a_goal_says_so_instead_of_nan_seconds(tmp_path, capsys):
    assert main(["-q", "train", "--setup", "i", "--trials", "0", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert out.rstrip().endswith("scoring episodes, no successful episode") and "nan" not in out, out


def _strict_json(text: str):
    """JSON as strict readers (JavaScript, jq) take it: Python's NaN and Infinity tokens are refused."""
    import json

    def refuse(token):
        raise ValueError(f"not strict JSON: {token}")

    return json.loads(text, parse_constant=refuse)


def test_an_undefined_mean_is_null_in_the_summary_and_in_evaluate_json(tmp_path, capsys):
    run = tmp_path / "r"
    assert main(["-q", "train", "--setup", "i", "--trials", "0", "--out", str(run)]) == 0
    assert _strict_json((run / "summary.json").read_text())["mean_success_duration_s"] is None
    capsys.readouterr()
    # The untrained policy does not score in one episode: no success to average.
    assert main(["-q", "evaluate", "--policy", str(run), "--episodes", "1", "--json"]) == 0
    res = _strict_json(capsys.readouterr().out)
    assert res["success_rate"] == 0.0 and res["mean_duration_s"] is None and res["mean_duration_all_s"] > 0


def test_a_count_of_one_is_singular(tmp_path, capsys):
    from imitq.words import count

    assert (count(1, "episode"), count(0, "episode"), count(2, "worker process", "worker processes")) == (
        "1 episode", "0 episodes", "2 worker processes")
    assert main(["-q", "evaluate", "--policy", "handcoded", "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    assert "(1 episode)," in out, out
    assert main(["-q", "train", "--setup", "i", "--trials", "0", "--window", "1", "--out", str(tmp_path / "r")]) == 0
    assert "over the last 1 scoring episode, " in capsys.readouterr().out


def test_evaluating_an_unfinished_run_says_it_has_not_finished(tmp_path, capsys):
    run = tmp_path / "run"  # stopped after some trials: a checkpoint, no policy yet
    run.mkdir()
    (run / "checkpoint.json").write_text("{}")
    assert main(["-q", "evaluate", "--policy", str(run), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"the run in {run} has not finished" in err and "--resume" in err, err


def test_figures_name_the_bad_file_in_one_line(tmp_path, capsys):
    """A corrupt config.json or metrics.csv is named, and an --out that is a file is refused, each in one line."""
    run = tmp_path / "run"
    run_experiment(ExperimentConfig(agent=setup_config("i"), trials=1), run, grid_spec(),
                   train_env=GridSoccerEnv("training"), test_env=GridSoccerEnv("scoring"))
    precious = tmp_path / "notes.txt"
    precious.write_text("mine")
    assert main(["figures", str(run), "--out", str(precious)]) == 2
    err = capsys.readouterr().err
    assert err == f"imitq: error: {precious}: a file is in the way of this output folder; choose another --out\n"
    assert precious.read_text() == "mine"
    for k, (name, text, match) in enumerate((
            ("config.json", "{", "config.json: cannot read"),
            ("config.json", "[1]", "config.json: expected a run's configuration, a JSON object with an 'agent' object"),
            ("config.json", '{"agent": {"gamma": "x"}}', "config.json: agent.gamma must be a number, got 'x'"),
            ("config.json", '{"window": "abc"}', "config.json: window must be a whole number >= 1, got 'abc'"),
            ("metrics.csv", b"\xff\xfe\x00 not text", "metrics.csv: cannot read ('utf-8' codec can't decode"),
            ("metrics.csv", "trial,kind,outcome,duration_s\n0,scoring\n", "metrics.csv: bad metrics column"),
            ("metrics.csv", "trial,outcome\n0,success\n", "metrics.csv: bad metrics column ('kind')"))):
        bad = tmp_path / f"bad_{k}_{name}"
        bad.mkdir()
        for f in ("config.json", "metrics.csv"):
            content = text if f == name else (run / f).read_text()
            (bad / f).write_bytes(content if isinstance(content, bytes) else content.encode())
        assert main(["figures", str(bad), "--out", str(tmp_path / "fig")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("imitq: error: ") and err.count("\n") == 1 and f"{bad}/{match}" in err, err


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


def _fake_run(path: Path, setup: str, gamma: float, rates: list[float], window: int = 2,
              outcomes: list[str] | None = None) -> Path:
    """A finished run folder (config.json, metrics.csv) with the given scoring success rates (and outcomes, default
    all successes), without any physics."""
    import csv
    import json

    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({"agent": {"setup": setup, "gamma": gamma}, "seed": 0,
                                                  "window": window}))
    with open(path / "metrics.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=("trial", "kind", "outcome", "duration_s", "success_rate",
                                           "mean_success_duration_s"))
        w.writeheader()
        for trial, rate in enumerate(rates):
            w.writerow({"trial": trial, "kind": "scoring", "outcome": outcomes[trial] if outcomes else "success",
                        "duration_s": 80.0, "success_rate": rate, "mean_success_duration_s": 80.0})
    return path


def test_figures_count_a_folder_given_twice_once_and_share_only_trials_every_run_has(tmp_path):
    import csv

    run = _fake_run(tmp_path / "a", "iv", 0.98, [0.5, 1.0])
    out = tmp_path / "fig"
    make_figures([run, Path(f"{run}/"), run.parent / "." / "a"], out)
    with open(out / "summary.csv", newline="") as fh:
        assert [r["seeds"] for r in csv.DictReader(fh)] == ["1"]
    # a 2-trial seed (2 goals) beside a 4-trial one (failures, then goals): the raw share over trials 1-2 only
    short = _fake_run(tmp_path / "s", "i", 0.98, [0.5, 1.0])
    long = _fake_run(tmp_path / "l", "i", 0.98, [0.0] * 4, outcomes=["failure", "failure", "success", "success"])
    make_figures([short, long], out)
    with open(out / "summary.csv", newline="") as fh:
        row = next(csv.DictReader(fh))
    assert row["seeds"] == "2" and row["trials"] == "2" and row["raw_first20"] == "0.50 (trials 1-2)", row


def test_figures_refuse_runs_of_different_windows_in_one_line(tmp_path, capsys):
    a = _fake_run(tmp_path / "a", "iv", 0.98, [0.5, 1.0], window=2)
    b = _fake_run(tmp_path / "b", "iv", 0.98, [0.5, 1.0], window=10)
    assert main(["figures", str(a), str(b), "--out", str(tmp_path / "fig")]) == 2
    assert capsys.readouterr().err == (f"imitq: error: {a} has a success window of 2, {b} one of 10: runs of different "
                                       "windows are not combined; give each window's runs on their own\n")


def test_a_grid_without_fig3_leaves_no_earlier_fig3_in_its_folder(tmp_path):
    out = tmp_path / "fig"
    fig2 = [_fake_run(tmp_path / s, s, 0.98, [0.5, 1.0]) for s in ("i", "iv")]
    make_figures([*fig2, _fake_run(tmp_path / "iv_97", "iv", 0.97, [0.5, 1.0])], out)
    assert (out / "fig3_duration.png").is_file()
    assert "](fig3_duration.png)" in (out / "report.md").read_text()
    paths = make_figures(fig2, out)  # the same folder again, now without other gammas: no Fig. 3
    assert not (out / "fig3_duration.png").exists() and out / "fig3_duration.png" not in paths
    report = (out / "report.md").read_text()
    assert "](fig2_success_rate.png)" in report and "fig3_duration.png" not in report
    assert "Fig. 3 is not drawn" in report


@pytest.mark.parametrize("setups_gammas, drawn", [
    ([("i", 0.98)], False),  # one run: no discounts to compare
    ([("iv", 0.98), ("iv", 0.98)], False),  # two seeds of one (setup, gamma)
    ([("i", 0.98), ("i", 0.97)], True),  # one setup at two gammas, not only setup iv
])
def test_fig3_is_drawn_only_where_one_setup_has_two_gammas(tmp_path, setups_gammas, drawn):
    runs = [_fake_run(tmp_path / f"{k}", s, g, [0.5, 1.0]) for k, (s, g) in enumerate(setups_gammas)]
    paths = make_figures(runs, tmp_path / "fig")
    assert ((tmp_path / "fig" / "fig3_duration.png") in paths) is drawn
    report = (tmp_path / "fig" / "report.md").read_text()
    assert ("](fig3_duration.png)" in report) is drawn and ("Fig. 3 is not drawn" in report) is not drawn


def test_the_report_says_whether_fig2s_order_holds():
    import numpy as np

    from imitq.figures import what_you_see

    def runs(end: float) -> list[dict]:
        return [{"success_rate": np.array([0.0, end]), "success": np.array([False, end > 0.5])}]

    order = {("i", 0.98): runs(0.0), ("ii", 0.98): runs(0.6), ("iii", 0.98): runs(0.1), ("iv", 0.98): runs(0.9)}
    assert "over trials 2-2, the second half of what all its curves reach, the mean success rates are i 0.00 (0 of 2 " \
           "scoring episodes won in trials 1-2), ii 0.60" in what_you_see(order)
    assert "holds over trials 2-2" in what_you_see(order)
    swapped = {**order, ("ii", 0.98): runs(0.95)}
    assert "does not hold" in what_you_see(swapped)
    longer = {**order, ("iv", 0.98): [{"success_rate": np.array([0.0, 0.0, 1.0]), "success": np.array([0, 0, 1]) > 0}]}
    assert "does not hold over trials 2-2" in what_you_see(longer)  # compared where every curve has a value
    # the second half, not the last point: iii's late burst does not put it above ii
    half = {**order, ("ii", 0.98): [{"success_rate": np.array([0.0, 0.8, 0.8, 0.8]), "success": np.ones(4) > 0}],
            ("iii", 0.98): [{"success_rate": np.array([0.0, 0.0, 0.1, 0.9]), "success": np.ones(4) > 0}],
            ("iv", 0.98): [{"success_rate": np.array([0.0, 1.0, 1.0, 1.0]), "success": np.ones(4) > 0}],
            ("i", 0.98): [{"success_rate": np.zeros(4), "success": np.zeros(4) > 0}]}
    assert "holds over trials 3-4" in what_you_see(half)
    # The paper's 200 trials: iii "near 100%" passes ii's 70 % and stays under iv; ii had been required above iii, so
    # the paper's own curves did not hold. iii above iv does not hold.
    late = {**order, ("ii", 0.98): runs(0.7), ("iii", 0.98): runs(0.85), ("iv", 0.98): runs(0.98)}
    assert "holds over trials 2-2" in what_you_see(late)
    assert "does not hold" in what_you_see({**late, ("iii", 0.98): runs(1.0)})


@pytest.mark.parametrize("command, hint", [(["train", "--setup", "i"], "--resume"),
                                           (["reproduce", "--quick"], "the same command again"),
                                           (["evaluate", "--policy", "x"], None)])
def test_an_interrupted_command_says_how_it_resumes_only_where_it_can(monkeypatch, capsys, command, hint):
    import imitq.cli as cli

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, f"cmd_{command[0]}", interrupted)  # the command's body: Ctrl-C at once
    assert main(command) == 130
    err = capsys.readouterr().err.strip()
    assert err.startswith("imitq: interrupted") and (hint in err if hint else err == "imitq: interrupted"), err


def test_evaluate_says_how_each_episode_went_as_it_ends(capsys, monkeypatch):
    import imitq.experiment

    play, calls = imitq.experiment.run_episode, []

    def interrupted_in_the_third(*args, **kwargs):  # Ctrl-C during the third episode, on a robot say
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return play(*args, **kwargs)

    monkeypatch.setattr(imitq.experiment, "run_episode", interrupted_in_the_third)
    assert main(["evaluate", "--policy", "handcoded", "--episodes", "5"]) == 130
    err = capsys.readouterr().err.splitlines()
    assert [line.split(":")[0] for line in err] == ["episode 1/5", "episode 2/5", "imitq"], err
    assert all(" after " in line and " s (" in line and "actions)" in line for line in err[:2]), err


def test_an_interrupted_teach_keeps_its_episodes_and_resume_records_the_rest_as_one_run_would(tmp_path, capsys,
                                                                                              monkeypatch):
    import numpy as np

    import imitq.experiment
    from imitq.dataset import load_teacher_episodes, teacher_info

    whole, part = tmp_path / "whole", tmp_path / "part"
    assert main(["-q", "teach", "--out", str(whole), "--episodes", "3"]) == 0
    play, calls = imitq.experiment.run_episode, []

    def interrupted_at_the_third_attempt(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return play(*args, **kwargs)

    monkeypatch.setattr(imitq.experiment, "run_episode", interrupted_at_the_third_attempt)
    assert main(["-q", "teach", "--out", str(part), "--episodes", "3"]) == 130
    err = capsys.readouterr().err
    kept = len(load_teacher_episodes(part))
    assert kept >= 1 and f"kept {kept} teacher episode" in err and "with --resume records the rest" in err, err
    assert teacher_info(part)["attempts"] == 2
    monkeypatch.setattr(imitq.experiment, "run_episode", play)
    assert main(["-q", "teach", "--out", str(part), "--episodes", "3", "--seed", "1", "--resume"]) == 2
    assert "recorded with another seed (0 in the dataset, 1 asked)" in capsys.readouterr().err
    # the same command without --resume would record over them: refused, the kept episodes untouched
    assert main(["-q", "teach", "--out", str(part), "--episodes", "3"]) == 2
    assert f"holds {kept} of 3 teacher episodes kept from an interrupted teach: --resume goes on" in \
        capsys.readouterr().err and len(load_teacher_episodes(part)) == kept
    assert main(["-q", "teach", "--out", str(part), "--episodes", "3", "--resume"]) == 0
    a, b = load_teacher_episodes(whole), load_teacher_episodes(part)
    assert len(a) == len(b) == 3 and teacher_info(part)["attempts"] == teacher_info(whole)["attempts"]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.states, y.states)
        np.testing.assert_array_equal(x.actions, y.actions)
        assert x.meta == y.meta
    capsys.readouterr()
    assert main(["-q", "teach", "--out", str(part), "--episodes", "2", "--resume"]) == 0
    assert "holds 3 teacher episodes already; none recorded" in capsys.readouterr().out


@pytest.mark.parametrize("taught, noted", [({}, False), ({"perception": "camera"}, True)])
def test_a_teacher_from_other_conditions_is_noted_in_one_line(tmp_path, capsys, taught, noted):
    import numpy as np

    from imitq.dataset import save_teacher_dataset
    from imitq.replay import Episode

    teacher = tmp_path / "teacher"
    save_teacher_dataset(teacher, [Episode(np.zeros((2, 27)), np.zeros(1, int), -np.ones(1), True, source="teacher",
                                           outcome="success")],
                         info={"teacher": "scripted", "seed": 0, "robot": None, "env_kwargs": taught})
    argv = ["-q", "train", "--setup", "ii", "--trials", "0", "--teacher-data", str(teacher), "--out", str(tmp_path / "r")]
    assert main(argv) == 0
    err = capsys.readouterr().err
    if noted:
        assert err == (f"imitq: note: the teacher in {teacher} played in the simulation with {{'perception': 'camera'}}; "
                       "this run plays in the simulation with its defaults\n")
    else:
        assert "note" not in err, err


def test_a_damaged_teacher_the_grid_recorded_is_not_blamed_on_a_flag_never_given(tmp_path, capsys):
    data = tmp_path / "teacher" / "robosapien" / "teacher-scripted-v0" / "data"
    data.mkdir(parents=True)
    (data / "metadata.json").write_text("{garbage")
    assert main(["-q", "reproduce", "--quick", "--setups", "iv", "--gammas", "--jobs", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"imitq: error: {tmp_path / 'teacher'}: cannot read the Minari dataset") and \
        "--teacher-data" not in err and err.count("\n") == 1, err
