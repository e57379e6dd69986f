"""The imitq command line's guards: bad input is refused in one line before anything is lost, and recorded or
learned work is never thrown away by a check that could have run first."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

from imitq.cli import main


def _one_error_line(err: str, start: str = "imitq: error: ") -> None:
    assert err.startswith(start) and err.count("\n") == 1 and "Traceback" not in err, err


def _episode(seed: int = 1):
    from imitq.replay import Episode

    return Episode(np.zeros((2, 27)), np.zeros(1, int), -np.ones(1), True, source="teacher", outcome="success",
                   meta={"kind": "training", "seed": seed})


# -- teach: a --rerun file inside --out, a save that fails --------------------------------------------------------------
@pytest.mark.parametrize("rerun", ["tq/x.rrd", "tq/sub/x.rrd", "./tq/../tq/x.rrd"])
def test_teach_refuses_a_rerun_file_inside_its_dataset_folder_before_recording(tmp_path, capsys, monkeypatch, rerun):
    monkeypatch.chdir(tmp_path)
    assert main(["-q", "teach", "--episodes", "1", "--out", "tq", "--rerun", rerun]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert f"--rerun {rerun}: the recording would be written inside --out tq" in err, err
    assert not (tmp_path / "tq").exists()  # refused before any episode or file


def test_teach_with_an_absolute_rerun_file_inside_out_is_refused_too(tmp_path, capsys):
    out = tmp_path / "tq"
    assert main(["-q", "teach", "--episodes", "1", "--out", str(out), "--rerun", str(out / "x.rrd")]) == 2
    _one_error_line(capsys.readouterr().err)
    assert not out.exists()


@pytest.mark.parametrize("ending", [None, KeyboardInterrupt])
def test_a_save_that_fails_keeps_the_episodes_beside_out_in_one_line(tmp_path, capsys, monkeypatch, ending):
    """Something put into --out while teaching (it is no longer a dataset alone): the recorded episodes go to a
    folder beside it, named in one line, and teach --resume goes on from there."""
    import imitq.teaching
    from imitq.dataset import load_teacher_episodes, teacher_info

    out = tmp_path / "tq"

    def record(teacher, env, n, seed, progress=True, callbacks=(), so_far=None):
        so_far.episodes.append(_episode())
        so_far.attempts += 1
        out.mkdir()
        (out / "notes.txt").write_text("mine")
        if ending is not None:
            raise ending
        return so_far.episodes

    monkeypatch.setattr(imitq.teaching, "record_teacher_episodes", record)
    assert main(["-q", "teach", "--episodes", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    aside = tmp_path / "tq.kept"
    assert f"kept the 1 teacher episode recorded in {aside} instead (teach --out {aside} --resume" in err, err
    assert len(load_teacher_episodes(aside)) == 1 and teacher_info(aside)["attempts"] == 1
    assert (out / "notes.txt").read_text() == "mine"


# -- a run whose values blow up ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("eta", ["3", "2", "1.0001", "1e300"])
def test_eta_beyond_one_is_refused_by_its_flag(capsys, eta):
    """The normalised step moves Q(s, a) by eta * delta: beyond 1 it overshoots the target, from 2 on it diverges
    (eta 1e300 had finished exit 0 with a policy of NaN that evaluate then refused)."""
    from imitq.cli import build_parser

    with pytest.raises(SystemExit) as exc:  # the parser alone: a value it took would not start a run here
        build_parser().parse_args(["train", "--setup", "i", "--eta", eta])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"argument --eta: eta must be a number in (0, 1], got {float(eta)!r}" in err, err


def test_eta_one_moves_q_onto_its_target():
    from imitq.config import setup_config

    assert setup_config("i", eta=1.0).eta == 1.0


def test_a_teacher_with_non_finite_rewards_is_refused_when_read(tmp_path):
    from imitq.dataset import TeacherDataError, load_teacher_episodes, save_teacher_dataset
    from imitq.replay import Episode

    path = tmp_path / "t"
    save_teacher_dataset(path, [_episode(), Episode(np.zeros((3, 27)), np.zeros(2, int), np.array([-1.0, np.inf]),
                                                    True, source="teacher", outcome="success")],
                         info={"teacher": "scripted"})
    with pytest.raises(TeacherDataError, match=r"t: episode 1 has non-finite rewards"):
        load_teacher_episodes(path, state_dim=27)


def test_weights_that_become_non_finite_stop_the_run_before_the_trial_is_written(tmp_path, capsys, monkeypatch):
    """One line, exit 2; the folder keeps the last finite checkpoint (trial 0), and writes no policy of NaN."""
    import json

    from imitq.agent import Agent

    after = Agent.after_episode

    def poisoned(self, item):
        after(self, item)
        if item.episode.meta.get("trial") == 1:
            self.q.W[0, 0] = np.nan

    monkeypatch.setattr(Agent, "after_episode", poisoned)
    run = tmp_path / "run"
    assert main(["-q", "train", "--setup", "i", "--trials", "3", "--out", str(run)]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert (f"{run}: the weights became non-finite (NaN or inf) in trial 1 (eta 0.2, gamma 0.98), so the run stopped; "
            "the folder keeps 1 completed trial") in err, err
    assert json.loads((run / "checkpoint.json").read_text())["trials_done"] == 1
    assert len((run / "metrics.csv").read_text().splitlines()) == 3  # the header and trial 0's two episodes
    assert not (run / "policy.npz").exists()


# -- reproduce: the grid's folders --------------------------------------------------------------------------------------
@pytest.mark.parametrize("setups, gammas, clash", [(["i"], ["0.97", "0.9700001"], "0.97 and 0.9700001"),
                                                    (["iv"], ["0.98000001"], "0.98 and 0.98000001")])
def test_gammas_that_name_the_same_run_folder_are_refused_naming_them(tmp_path, capsys, setups, gammas, clash):
    """Run folders are named by the discount's %g: 0.97 and 0.9700001 had shared one, the second run refused after
    the first had played ("give the grid another --out")."""
    out = tmp_path / "rpg"
    argv = ["-q", "reproduce", "--setups", *setups, "--gammas", *gammas, "--seeds", "1", "--trials", "1", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert f"gammas {clash} would share the run folders setup-iv_gamma0.9" in err, err
    assert not out.exists()


def _fake_recording(monkeypatch, calls=None):
    """The teacher's recording as a grid makes it, without playing: one episode per one asked."""
    import imitq.teaching

    def record(teacher, env, n, seed, progress=True, callbacks=(), so_far=None):
        if calls is not None:
            calls.append((n, seed))
        return [_episode(k) for k in range(n)]

    monkeypatch.setattr(imitq.teaching, "record_teacher_episodes", record)


def test_the_teacher_a_grid_records_keeps_its_world_in_the_env_spec(tmp_path, monkeypatch):
    """OUT/teacher of a grid under --variation: recover_environment() had made the nominal env."""
    from dataclasses import asdict

    from imitq.dataset import _find_dataset
    from imitq.reproduce import ensure_teacher
    from tasks.variation import load_variation

    _fake_recording(monkeypatch)
    kw = {"variation": asdict(load_variation("friction"))}
    ensure_teacher(tmp_path, 2, progress=False, env_kwargs=kw)
    import minari

    ds = minari.MinariDataset(str(_find_dataset(tmp_path / "teacher") / "data"))
    for spec in (ds.spec.env_spec, ds.recover_environment(eval_env=True).spec):
        assert spec.kwargs["variation"] == kw["variation"], spec.kwargs


@pytest.mark.parametrize("argv, says", [
    (["--teacher-episodes", "3"], "with 2 episodes (3 asked)"),
    (["--teacher-episodes", "2", "--variation", "friction"], "with conditions the defaults ({'variation': {"),
])
def test_a_grid_refuses_the_teacher_an_earlier_grid_recorded_in_other_conditions(tmp_path, capsys, monkeypatch, argv,
                                                                                  says):
    calls = []
    _fake_recording(monkeypatch, calls)
    out = tmp_path / "grid"
    base = ["-q", "reproduce", "--setups", "iv", "--gammas", "--seeds", "1", "--trials", "1", "--jobs", "1",
            "--out", str(out)]
    assert main([*base, "--teacher-episodes", "2"]) == 0, capsys.readouterr().err
    assert calls == [(2, 0)]
    capsys.readouterr()
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    assert main([*base, *argv]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert f"imitq: error: {out / 'teacher'} holds the teacher an earlier grid recorded, {says}" in err, err
    assert f"give it as --teacher-data {out / 'teacher'} to use it as it is" in err, err
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before and calls == [(2, 0)]
    # the same command again goes on with it
    assert main([*base, "--teacher-episodes", "2"]) == 0, capsys.readouterr().err


# -- evaluate: a crafted policy file -----------------------------------------------------------------------------------
@pytest.fixture
def soccer_policy(tmp_path):
    run = tmp_path / "run"
    assert main(["-q", "train", "--setup", "i", "--trials", "0", "--out", str(run)]) == 0
    return run


def _edit_policy(run, edit) -> None:
    import json

    path = run / "policy.json"
    meta = json.loads(path.read_text())
    edit(meta)
    path.write_text(json.dumps(meta))


def test_a_feature_group_that_asks_for_terabytes_is_refused_before_allocating(soccer_policy, capsys):
    """[[0, 1], 1000000] had built a Q of 10^12 x 4 weights first: a 29 TiB ArrayMemoryError traceback."""
    _edit_policy(soccer_policy, lambda m: m["features"]["groups"].__setitem__(0, [[0, 1], 1000000]))
    assert main(["-q", "evaluate", "--policy", str(soccer_policy), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert re.search(r"policy.json: feature configuration needs weights \(\d{13}, 4\), policy.npz has \(20790, 4\)", err), err


def test_a_policy_with_actions_the_world_has_not_is_refused_before_any_episode(soccer_policy, capsys):
    def fifth(m):
        amap = m["action_map"]
        amap["names"].append("kick")
        amap["heads"].append(0)
        amap["modes"].append(amap["modes"][0])

    _edit_policy(soccer_policy, fifth)
    assert main(["-q", "evaluate", "--policy", str(soccer_policy), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert ("its actions are walk_forward, walk_backward, turn_right, turn_left, kick, the soccer world's "
            "walk_forward, walk_backward, turn_right, turn_left") in err, err


def test_a_grid_whose_teacher_fails_too_often_ends_in_one_line(tmp_path, capsys, monkeypatch):
    import imitq.teaching

    def record(teacher, env, n, seed, progress=True, callbacks=(), so_far=None):
        raise imitq.teaching.TeachingError(f"the teacher succeeded in only 1 of 25 episodes; wanted {n}")

    monkeypatch.setattr(imitq.teaching, "record_teacher_episodes", record)
    out = tmp_path / "grid"
    assert main(["-q", "reproduce", "--setups", "iv", "--gammas", "--seeds", "1", "--trials", "1", "--jobs", "1",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert err == (f"imitq: error: recording {out / 'teacher'}: the teacher succeeded in only 1 of 25 episodes; "
                   "wanted 36\n"), err


# -- train: a folder that holds a run, a run another process writes ------------------------------------------------------
def test_a_folder_holding_only_config_json_is_a_run(tmp_path, capsys):
    """A run killed in its first trial leaves config.json alone: a new run of another configuration had overwritten
    it without a word."""
    import json

    from imitq.agent import setup_config
    from imitq.experiment import ExperimentConfig

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(text := json.dumps(ExperimentConfig(agent=setup_config("iv")).to_json()))
    assert main(["-q", "train", "--setup", "i", "--seed", "3", "--trials", "1", "--out", str(run)]) == 2
    assert capsys.readouterr().err == f"imitq: error: {run} already holds a run; pass --resume or choose another --out\n"
    assert (run / "config.json").read_text() == text
    assert sorted(p.name for p in run.iterdir()) == [".lock", "config.json"]  # the run's lock, taken to read it


def _hold_lock(path):
    """A process that holds the flock on `path` until it is killed (as a run's writer does)."""
    import subprocess

    code = ("import fcntl, os, sys\nfd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)\nfcntl.flock(fd, fcntl.LOCK_EX)\n"
            "os.write(fd, str(os.getpid()).encode())\nprint('held', flush=True)\nsys.stdin.read()\n")
    holder = subprocess.Popen([sys.executable, "-c", code, str(path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True)
    assert holder.stdout.readline().strip() == "held"
    return holder


@pytest.mark.skipif(sys.platform == "win32", reason="flock is POSIX")
def test_a_second_writer_of_a_run_is_refused_and_a_killed_one_leaves_it_resumable(tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["-q", "train", "--setup", "i", "--trials", "1", "--out", str(run)]
    assert main(argv) == 0
    capsys.readouterr()
    holder = _hold_lock(run / ".lock")  # another `imitq train ... --resume` at work in the folder
    try:
        assert main([*argv[:-4], "--trials", "2", "--out", str(run), "--resume"]) == 2
        err = capsys.readouterr().err
        assert err == (f"imitq: error: {run}: another process (pid {holder.pid}) is writing this run; wait for it to "
                       "end, or choose another folder\n"), err
    finally:
        holder.kill()  # killed, as by a power cut or kill -9: the system releases its lock
        holder.wait()
    assert main([*argv[:-4], "--trials", "2", "--out", str(run), "--resume"]) == 0, capsys.readouterr().err
    assert len((run / "metrics.csv").read_text().splitlines()) == 5


@pytest.mark.skipif(sys.platform == "win32", reason="flock is POSIX")
def test_two_new_runs_into_one_folder_do_not_both_run(tmp_path, capsys):
    """The second's checks came before the first wrote anything: it is refused once it finds the folder locked."""
    run = tmp_path / "run"
    run.mkdir()
    holder = _hold_lock(run / ".lock")
    try:
        assert main(["-q", "train", "--setup", "i", "--trials", "1", "--out", str(run)]) == 2
        assert f"another process (pid {holder.pid}) is writing this run" in capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()
    assert not (run / "config.json").exists()


def test_runs_go_on_where_the_system_has_no_flock(tmp_path, monkeypatch):
    from imitq.agent import setup_config
    from imitq.experiment import ExperimentConfig, run_experiment

    sys.path.insert(0, str(Path(__file__).parent))
    from test_imitq_toys import GridSoccerEnv, grid_spec

    monkeypatch.setitem(sys.modules, "fcntl", None)  # as on Windows: `import fcntl` fails
    summary = run_experiment(ExperimentConfig(agent=setup_config("i"), trials=1), tmp_path / "run", grid_spec(),
                             train_env=GridSoccerEnv("training"), test_env=GridSoccerEnv("scoring"))
    assert summary["trials"] == 1 and not (tmp_path / "run" / ".lock").exists()


# -- figures -----------------------------------------------------------------------------------------------------------
def _toy_run(path, setup="i", gamma=0.98):
    from imitq.agent import setup_config
    from imitq.experiment import ExperimentConfig, run_experiment

    sys.path.insert(0, str(Path(__file__).parent))
    from test_imitq_toys import GridSoccerEnv, grid_spec

    run_experiment(ExperimentConfig(agent=setup_config(setup, gamma=gamma), trials=2, window=2), path, grid_spec(),
                   train_env=GridSoccerEnv("training"), test_env=GridSoccerEnv("scoring"))
    return path


def test_a_figure_that_fails_to_save_leaves_no_temporary_file_and_keeps_the_earlier_one(tmp_path, monkeypatch):
    import matplotlib.figure

    run, out = _toy_run(tmp_path / "run"), tmp_path / "fig"
    out.mkdir()
    (out / "fig2_success_rate.png").write_bytes(b"the earlier figure")

    def half_written(self, fname, *args, **kwargs):
        Path(fname).write_bytes(b"half a png")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", half_written)
    with pytest.raises(OSError):
        __import__("imitq.figures").figures.make_figures([run], out)
    assert sorted(p.name for p in out.iterdir()) == ["fig2_success_rate.png"]  # no temporary file left
    assert (out / "fig2_success_rate.png").read_bytes() == b"the earlier figure"


def test_figures_are_written_beside_a_stale_file_in_the_old_temporary_name(tmp_path):
    """A fixed temporary name (.fig2_success_rate.png.tmp.png) is shared by every writer, and a leftover in its
    place (here a folder) broke the next call."""
    from imitq.figures import make_figures

    run, out = _toy_run(tmp_path / "run"), tmp_path / "fig"
    (out / ".fig2_success_rate.png.tmp.png").mkdir(parents=True)
    make_figures([run], out)
    assert (out / "fig2_success_rate.png").read_bytes()[:4] == b"\x89PNG"


# -- teach --resume at or below the episodes kept; a partial teacher noted -----------------------------------------------
def _partial_teacher(path, kept=2, wanted=3):
    from imitq.dataset import save_teacher_dataset

    save_teacher_dataset(path, [_episode(k) for k in range(kept)],
                         info={"teacher": "scripted", "seed": 0, "robot": None, "env_kwargs": {}, "attempts": kept,
                               "wanted": wanted})
    return path


def test_teach_resume_finishes_an_interrupted_dataset_at_the_episodes_it_holds(tmp_path, capsys):
    """--resume --episodes N with N the episodes kept had said 'none recorded' and left the dataset marked interrupted
    (wanted 3), so that every later teach refused it."""
    from imitq.cli import _kept_teaching
    from imitq.dataset import load_teacher_episodes, teacher_info

    teacher = _partial_teacher(tmp_path / "t")
    assert main(["-q", "teach", "--out", str(teacher), "--episodes", "1", "--resume"]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert (f"--episodes 1: {teacher} holds 2 teacher episodes already, kept from an interrupted teach of 3; give "
            "--episodes 2 to finish it with them, or more to record the rest") in err, err
    assert main(["-q", "teach", "--out", str(teacher), "--episodes", "2", "--resume"]) == 0
    out = capsys.readouterr().out
    assert out == f"{teacher} holds 2 teacher episodes, the 2 asked; none recorded, the dataset is complete\n", out
    assert teacher_info(teacher)["wanted"] == 2 and _kept_teaching(teacher) is None
    assert len(load_teacher_episodes(teacher)) == 2


def test_train_notes_a_teacher_that_an_interrupted_teach_kept(tmp_path, capsys):
    teacher = _partial_teacher(tmp_path / "t")
    assert main(["-q", "train", "--setup", "ii", "--trials", "0", "--teacher-data", str(teacher),
                 "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err
    assert err == (f"imitq: note: the teacher in {teacher} holds 2 of the 3 episodes its teach was asked for (it was "
                   f"interrupted); `imitq teach --out {teacher} --resume` records the rest\n"), err


# -- a learner flag that changes nothing ---------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, says", [
    (["train", "--setup", "i", "--trials", "1", "--resolution-1d", "4"],
     "--resolution-1d sets the generic features on 1 variable, and --subset-sizes 2,3 makes none; add 1 to "
     "--subset-sizes, or leave --resolution-1d out"),
    (["train", "--setup", "i", "--trials", "1", "--subset-sizes", "2", "--resolution-3d", "4"],
     "--resolution-3d sets the generic"),
    (["reproduce", "--quick", "--setups", "i", "--trials", "1", "--jobs", "1", "--subset-sizes", "1,3",
      "--resolution-2d", "4"], "--resolution-2d sets the generic"),
])
def test_a_resolution_flag_of_a_subset_size_not_built_is_refused(tmp_path, capsys, argv, says):
    """It left the policy byte-identical, but config.json recorded it and a --resume without it was refused."""
    out = tmp_path / "out"
    assert main(["-q", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert err.startswith(f"imitq: error: {says}"), err
    assert not out.exists()


def test_a_resolution_flag_of_a_subset_size_built_reaches_the_features():
    from imitq.cli import agent_from_args, build_parser

    args = build_parser().parse_args(["train", "--setup", "i", "--subset-sizes", "1,2", "--resolution-1d", "4"])
    assert agent_from_args(args).features.resolution(1) == 4


# -- empty and blank paths ---------------------------------------------------------------------------------------------
BLANK = [
    (["train", "--setup", "i", "--out", "{}"], "--out", "a folder"),  # had written into the default folder
    (["train", "--setup", "ii", "--teacher-data", "{}"], "--teacher-data", "a folder"),
    (["train", "--setup", "i", "--rerun", "{}"], "--rerun", "a .rrd path, spawn or serve"),  # had recorded nothing
    (["train", "--setup", "i", "--robot", "{}"], "--robot", "a robot URL"),  # had run in the simulation
    (["teach", "--out", "{}"], "--out", "a folder"),
    (["teach", "--robot", "URL", "--tracker", "{}"], "--tracker", "a tracker spec"),
    (["teach", "--variation", "{}"], "--variation", "a preset name or a file"),
    (["teach", "--gait", "{}"], "--gait", "a file"),
    (["teach", "--odometry", "{}"], "--odometry", "a file"),
    (["teach", "--perception", "{}"], "--perception", "a perception mode"),
    (["evaluate", "--policy", "{}"], "--policy", "a policy file, a run folder or handcoded"),
    (["evaluate", "--policy", "handcoded", "--out", "{}"], "--out", "a folder"),
    (["figures", "RUN", "--out", "{}"], "--out", "a folder"),  # had written into the current folder
    (["figures", "{}"], "RUN_DIR", "a folder"),
    (["reproduce", "--out", "{}"], "--out", "a folder"),
    (["reproduce", "--teacher-data", "{}"], "--teacher-data", "a folder"),
    (["reproduce", "--backend", "ray", "--address", "{}"], "--address", "a cluster address"),
    (["view", "{}"], "path", "a file"),
]


@pytest.mark.parametrize("blank", ["", "   "])
@pytest.mark.parametrize("argv, flag, what", BLANK, ids=[" ".join(a) for a, _, _ in BLANK])
def test_an_empty_or_blank_path_is_refused_by_its_flag(capsys, argv, flag, what, blank):
    from imitq.cli import build_parser

    with pytest.raises(SystemExit) as exc:  # the parser alone: a value it took would start a command here
        build_parser().parse_args([a.replace("{}", blank) for a in argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {flag}: expected {what}, got {blank!r}" in err and err.count("\n") == 1, err


# -- one declaration per fact --------------------------------------------------------------------------------------------
def _help(cmd: str, capsys) -> str:
    with pytest.raises(SystemExit):
        main([cmd, "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_reproduce_s_help_says_the_grid_its_constants_declare(capsys, monkeypatch):
    import imitq.reproduce as rep

    monkeypatch.setitem(rep.GRID, "seeds", 7)
    monkeypatch.setitem(rep.GRID, "trials", 123)
    monkeypatch.setitem(rep.QUICK, "trials", 31)
    monkeypatch.setattr("imitq.cli.FIG3_GAMMAS", (0.5, 0.75))
    text = _help("reproduce", capsys)
    for said in ("seeds per configuration (default 7)", "trials per run (default 123)", "Fig. 2 only: 1 seed x 31 trials",
                 "Fig. 3's discounts for setup iv (default 0.5 0.75;"):
        assert said in text, said


def test_help_texts_name_what_the_world_and_the_recorder_declare(capsys, monkeypatch):
    import tasks
    import tasks.soccer
    from imitq import cli_world
    from imitq.callbacks import EPISODE_FILTERS

    assert cli_world.TASK_NAMES == tuple(tasks.TASK_NAMES)  # held here so that the parser imports no world
    monkeypatch.setattr(tasks.soccer, "PERCEPTION_MODES", ("ground_truth", "camera", "sonar"))
    monkeypatch.setattr(tasks.soccer, "START_POSES", ("given", "unknown", "guessed"))
    monkeypatch.setattr("imitq.cli.DEFAULT_LOGS", Path("elsewhere"))
    text = _help("evaluate", capsys)
    assert "simulation: ground_truth or camera or sonar (default ground_truth;" in text, text
    assert "simulation: given or unknown or guessed (default given:" in text, text
    assert "--rerun-episodes {" + ",".join(EPISODE_FILTERS) + "}" in text
    assert "--task {" + ",".join(cli_world.TASK_NAMES) + "}" in text
    assert "dataset folder (default elsewhere/teacher)" in _help("teach", capsys)


def test_the_teacher_s_setups_are_named_from_the_setups_that_learn_from_one(capsys):
    from imitq.cli import TEACHER_SETUPS

    assert TEACHER_SETUPS == ("ii", "iv")
    assert "teacher dataset (needed by setups ii and iv)" in _help("train", capsys)


def test_figures_read_fig2_s_discount_from_its_declaration(monkeypatch):
    import imitq.figures as figures

    runs = [{"success_rate": np.array([0.0, 1.0]), "success": np.array([False, True])}]
    groups = {("i", 0.97): runs, ("ii", 0.97): runs}
    monkeypatch.setattr(figures, "FIG2_GAMMA", 0.97)
    assert figures.what_you_see(groups).startswith("What Fig. 2 shows (gamma 0.97): over trials 2-2")


def test_an_unknown_start_pose_is_named_in_the_command_line_s_words(capsys):
    """It had printed the Python tuple ('given', 'unknown')."""
    assert main(["-q", "evaluate", "--policy", "handcoded", "--start-pose", "bogus", "--episodes", "1"]) == 2
    assert capsys.readouterr().err == "imitq: error: --start-pose: expected one of given, unknown, got 'bogus'\n"


# -- messages that name what they are about ------------------------------------------------------------------------------
def test_a_teacher_with_actions_outside_the_world_s_names_the_dataset_and_the_episode(tmp_path, capsys):
    """It had said "teacher episode has actions outside 0..3", naming neither."""
    from imitq.dataset import save_teacher_dataset
    from imitq.replay import Episode

    teacher = tmp_path / "t"
    save_teacher_dataset(teacher, [_episode(), Episode(np.zeros((3, 27)), np.array([1, 7]), -np.ones(2), True,
                                                       source="teacher", outcome="success")],
                         info={"teacher": "scripted"})
    assert main(["-q", "train", "--setup", "ii", "--trials", "1", "--teacher-data", str(teacher),
                 "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err == f"imitq: error: --teacher-data: {teacher}: episode 1 has actions outside 0..3 (7)\n", err
    assert not (tmp_path / "r").exists()


def test_teacher_actions_outside_the_action_space_name_the_episode(tmp_path):
    from imitq.dataset import TeacherDataError, load_teacher_episodes, save_teacher_dataset
    from imitq.replay import Episode

    teacher = tmp_path / "t"
    save_teacher_dataset(teacher, [_episode(), Episode(np.zeros((3, 27)), np.array([1, 7]), -np.ones(2), True,
                                                       source="teacher", outcome="success")],
                         info={"teacher": "scripted"})  # a Discrete(4) space that the episode's 7 leaves
    with pytest.raises(TeacherDataError, match=r"t: episode 1 has actions outside 0\.\.3 \(7\)"):
        load_teacher_episodes(teacher, state_dim=27, n_actions=4)


def test_the_agent_names_the_teacher_episode_it_refuses():
    from imitq.agent import Agent, setup_config
    from imitq.replay import Episode

    sys.path.insert(0, str(Path(__file__).parent))
    from test_imitq_toys import grid_spec

    spec = grid_spec()
    good = Episode(np.zeros((2, spec.dim)), np.zeros(1, int), -np.ones(1), True, source="teacher", outcome="success")
    bad = Episode(np.zeros((2, spec.dim)), np.array([9]), -np.ones(1), True, source="teacher", outcome="success")
    with pytest.raises(ValueError, match=r"^teacher episode 1 has actions outside 0\.\.3$"):
        Agent(spec, setup_config("ii"), [good, bad])


@pytest.mark.parametrize("flag, value, says", [
    ("--resolution-2d", "0", r"features.resolution_2d must be a whole number in [1, 100], got 0"),
    ("--resolution-1d", "1001", r"features.resolution_1d must be a whole number in [1, 1000], got 1001"),
    ("--gamma", "2", r"gamma must be a number in (0, 1], got 2.0"),  # a number field stays "a number"
])
def test_a_whole_number_field_s_range_says_whole_number(capsys, flag, value, says):
    from imitq.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--setup", "i", flag, value])
    err = capsys.readouterr().err
    assert f"argument {flag}: {says}" in err, err


@pytest.mark.parametrize("command, resume, hint", [
    (["train", "--setup", "i"], False, " (the run resumes with --resume)"),
    (["train", "--setup", "i"], True, " (the same command resumes the run)"),
    (["teach"], True, " (the same command goes on from the episodes kept)"),
])
def test_a_refused_write_says_how_to_go_on_in_the_terms_of_the_command_given(tmp_path, capsys, monkeypatch, command,
                                                                              resume, hint):
    """Under --resume the hint had still said to pass --resume."""
    import errno
    import os

    import imitq.cli as cli

    def full(args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp_path / "metrics.csv"))

    monkeypatch.setattr(cli, f"cmd_{command[0]}", full)
    assert main(["-q", *command, *(["--resume"] if resume else [])]) == 1
    assert capsys.readouterr().err == f"imitq: error: {tmp_path / 'metrics.csv'}: No space left on device{hint}\n"
