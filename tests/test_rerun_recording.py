"""imitq.recording: the experiment recorder, its targets and errors, curves from run folders, and `view`'s checks."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from imitq import recording
from imitq.recording import log_curves, make_recorder, view
from tests.rrd_helpers import assert_views_show_data, private_home, read, view_queries  # noqa: F401 (fixture)

pytestmark = pytest.mark.filterwarnings("error::rerun.error_utils.RerunWarning")


def series(chunks: list, component: str, index: str) -> tuple[np.ndarray, list]:
    times, values = [], []
    for c in chunks:
        if c.is_static:
            continue
        rb = c.to_record_batch()
        col = rb.column(index)
        if pa.types.is_duration(col.type):
            col = col.cast(pa.int64())
        times.append(np.asarray(col.to_numpy(), dtype=np.float64))
        values += [v[0] if isinstance(v, list) and len(v) == 1 else v for v in rb.column(component).to_pylist()]
    t = np.concatenate(times) if times else np.zeros(0)
    order = np.argsort(t, kind="stable")
    return t[order], [values[i] for i in order]


def test_recording_module_does_not_import_the_simulator() -> None:
    code = ("import sys, imitq.recording; bad = [m for m in ('mujoco', 'dm_control', 'tasks') if m in sys.modules]; "
            "print(','.join(bad)); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, f"imitq.recording imported {proc.stdout.strip()} {proc.stderr[-500:]}"


# -- targets and errors ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("target", ["foo", "viewer", "out.txt", "", "run.rrd.bak"])
def test_unknown_target_is_a_clear_error(tmp_path: Path, target: str) -> None:
    with pytest.raises(ValueError, match="rerun target"):
        make_recorder(target, run_dir=tmp_path)


def test_bad_paths_and_options(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(ValueError, match="is a file, so no recording can be written there"):
        make_recorder(str(blocker / "sub" / "x.rrd"), run_dir=tmp_path)
    (tmp_path / "dir.rrd").mkdir()
    with pytest.raises(ValueError, match="is a directory"):
        make_recorder("dir.rrd", run_dir=tmp_path)
    with pytest.raises(ValueError, match="every"):
        make_recorder("x.rrd", run_dir=tmp_path, every=0)
    with pytest.raises(ValueError, match="episodes must be one of"):
        make_recorder("x.rrd", run_dir=tmp_path, episodes="some")


def test_relative_paths_go_under_run_dir_and_never_overwrite(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    first = make_recorder("rec/run.rrd", run_dir=run_dir)
    first.on_run_start({"setup": "i", "seed": 1}, run_dir)
    first.on_episode_end(0, "scoring", 1, "timeout", -84.0, 84, 302.4, 0.0)
    first.on_run_end()
    assert (run_dir / "rec" / "run.rrd").is_file()
    second = make_recorder("rec/run.rrd", run_dir=run_dir)
    second.on_run_end()
    assert second.description.endswith("run.part1.rrd")
    assert (run_dir / "rec" / "run.rrd").stat().st_size > 0
    # a command that ended before its first episode (a bad --out, say) leaves no stub part behind
    assert not (run_dir / "rec" / "run.part1.rrd").exists()


def test_commands_sharing_a_folder_are_separate_recordings_and_a_resumed_run_is_one(tmp_path: Path) -> None:
    def rid(name: str, resumable: bool) -> str:
        rec = make_recorder(name, run_dir=tmp_path, resumable=resumable)
        rec.on_run_end()
        return rec.stream.get_recording_id()

    a, b = rid("a.rrd", False), rid("b.rrd", False)
    assert a != b  # two evaluations into one folder: the viewer must not merge them
    assert rid("a.rrd", False) == a  # derived from the file, not drawn
    assert rid("run.rrd", True) == rid("run2.rrd", True)  # a run's parts: one recording, by its folder


def test_view_checks_the_file_before_starting_a_viewer(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no such recording"):
        view(tmp_path / "missing.rrd")
    txt = tmp_path / "notes.txt"
    txt.write_text("hello")
    with pytest.raises(ValueError, match="not an .rrd file"):
        view(txt)
    fake = tmp_path / "fake.rrd"
    fake.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="not a rerun recording"):
        view(fake)
    with pytest.raises(ValueError, match="not a file"):
        view(tmp_path)


def test_viewer_commands_without_a_display_say_so_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """`imitq view` and `--rerun spawn` on a headless machine: one line naming what to do instead, exit status 2, and
    no viewer started (it would fail only after starting, with a Rust error; spawn raised a traceback)."""
    from imitq import cli
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    started: list[object] = []
    monkeypatch.setattr(recording.subprocess, "call", lambda *a, **k: started.append(a) or 0)
    monkeypatch.setattr(recording, "spawn_viewer", lambda *a, **k: started.append(a))
    rrd = tmp_path / "a run" / "run.rrd"  # the hint is a command to paste: the path quoted, the binary by its path
    rrd.parent.mkdir()
    rrd.write_bytes(recording._RRD_MAGIC + b"\0" * 16)
    assert cli.main(["view", str(rrd)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "imitq view needs a display" in err, err
    assert f"run `{recording.rerun_binary()} --serve-web --bind 127.0.0.1 '{rrd}'` and open" in err, err
    run = tmp_path / "run"
    assert cli.main(["-q", "train", "--setup", "i", "--trials", "0", "--out", str(run), "--rerun", "spawn"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--rerun spawn needs a display" in err and "--rerun serve" in err, err
    assert not started and not run.exists()


# A stand-in for rerun's viewer binary ($RERUN_CLI_PATH): it writes its arguments to a file and, given --port, listens
# where --bind and --port say for a few seconds, as the viewer's own gRPC server does.
_FAKE_VIEWER = """#!{python}
import json, socket, sys, time
args = sys.argv[1:]
open({log!r}, "a").write(json.dumps(args) + "\\n")
if "--port" in args:
    host = args[args.index("--bind") + 1] if "--bind" in args else "0.0.0.0"
    with socket.create_server((host, int(args[args.index("--port") + 1]))):
        time.sleep(5)
"""


def test_the_native_viewer_is_bound_to_loopback(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """`imitq view` and `--rerun spawn` start rerun's viewer with `--bind 127.0.0.1`: without it the viewer's own gRPC
    server listens on every interface (rr.spawn passes no bind address), which would publish the run to the network."""
    from imitq import cli
    log = tmp_path / "viewer_args.jsonl"
    fake = tmp_path / "rerun"
    fake.write_text(_FAKE_VIEWER.format(python=sys.executable, log=str(log)))
    fake.chmod(0o755)
    monkeypatch.setenv("RERUN_CLI_PATH", str(fake))
    monkeypatch.setenv("DISPLAY", ":99")
    rrd = tmp_path / "run.rrd"
    rrd.write_bytes(recording._RRD_MAGIC + b"\0" * 16)
    assert cli.main(["view", str(rrd)]) == 0
    uri = recording.spawn_viewer(grpc_port=0)  # 0: any free port
    port = int(uri.split("127.0.0.1:")[1].split("/")[0])
    view_args, spawn_args = (json.loads(line) for line in log.read_text().splitlines())
    assert view_args == ["--bind", "127.0.0.1", str(rrd)]
    assert spawn_args[:4] == ["--bind", "127.0.0.1", "--port", str(port)] and uri.startswith("rerun+http://127.0.0.1:")


# -- the recorder on the hook ------------------------------------------------------------------------------------------


def _drive(rec, env, *, trials: int, actions: int, config: dict) -> list[tuple]:
    """Call the hook like imitq.experiment.run_experiment does (training then scoring episode per trial)."""
    ended = []
    rec.on_run_start({"trials": trials, **config}, None)  # an experiment's config names its trials
    for trial in range(trials):
        for j, kind in enumerate(("training", "scoring")):
            ep = 2 * trial + j
            # As in run_experiment: the hook hears of the episode before the env is reset.
            rec.on_episode_start(trial, kind, ep, env)
            env.reset(seed=trial, options={"position": trial % 10})
            ret = 0.0
            for k in range(actions):
                _, r, term, trunc, info = env.step(k % 4)
                ret += r
                rec.on_step(env, k % 4, r, info)
            outcome = "success" if (trial + j) % 3 == 0 else "timeout"
            rate = (trial + 1) / (trials + 1)
            rec.on_episode_end(trial, kind, ep, outcome, ret, actions, 3.6 * actions + trial, rate)
            ended.append((trial, kind, ep, outcome, ret, 3.6 * actions + trial, rate))
    rec.on_run_end()
    return ended


@pytest.fixture(scope="module")
def scoring_env():
    import gymnasium as gym
    env = gym.make("RoboSapien/ScoringTest-v0")
    yield env
    env.close()


def test_recorder_every_and_episode_filter(tmp_path: Path, scoring_env) -> None:
    from tasks.rerun_world import WorldLogger

    rec = make_recorder("exp.rrd", run_dir=tmp_path, every=2, episodes="scoring", world_logger=WorldLogger())
    ended = _drive(rec, scoring_env, trials=5, actions=1, config={"agent": {"setup": "iv", "gamma": 0.98}, "seed": 7,
                                                                  "duration_window": 2})
    data = read(tmp_path / "exp.rrd")
    assert_views_show_data(tmp_path / "exp.rrd", set(data))
    # World: scoring episodes of trials 0, 2, 4 only (episode indices 1, 5, 9), one reset + one action each.
    _, episodes = series(data["world/robot/trunk"], "Transform3D:translation", "episode")
    t, _ = series(data["world/robot/trunk"], "episode", "episode")
    assert sorted(set(t.astype(int))) == [1, 5, 9]
    assert len(episodes) == 3 * (1 + 90)  # 25 Hz over one 3.6 s action, plus the reset pose
    _, labels = series(data["action"], "TextLog:text", "episode")
    assert labels == ["walk_forward"] * 3
    # Summaries: every episode, whether drawn or not.
    for kind in ("training", "scoring"):
        trials, returns = series(data[f"experiment/{kind}/return"], "Scalars:scalars", "trial")
        want = [e for e in ended if e[1] == kind]
        assert [int(x) for x in trials] == [e[0] for e in want]
        np.testing.assert_allclose(returns, [e[4] for e in want])
        _, outcomes = series(data[f"experiment/{kind}/outcome"], "TextLog:text", "trial")
        assert outcomes == [e[3] for e in want]
    # Curves: the scoring success rate per trial, and the mean of the last 2 successful durations.
    trials, rate = series(data["curves/iv/seed7/success_rate"], "Scalars:scalars", "trial")
    scoring = [e for e in ended if e[1] == "scoring"]
    np.testing.assert_allclose(rate, [e[6] for e in scoring])
    _, dur = series(data["curves/iv/seed7/duration_s"], "Scalars:scalars", "trial")
    done, expect = [], []
    for e in scoring:
        if e[3] == "success":
            done = (done + [e[5]])[-2:]
        if done:
            expect.append(float(np.mean(done)))
    np.testing.assert_allclose(dur, expect)
    config = data["experiment/config"]
    assert all(c.is_static for c in config)
    # The geometry went in once (one static row per geom) even though three episodes were drawn.
    geoms = [e for e, chunks in data.items() if e.startswith("world/") and all(c.is_static for c in chunks)]
    assert len([e for e in geoms if e.startswith("world/robot/")]) >= 9
    for entity in geoms:
        assert sum(c.num_rows for c in data[entity]) == 1, entity


class _RobotLikeEnv:
    """An env with no simulated world behind it (like the real robot's dm_env)."""

    def reset(self, seed=None, options=None):
        return np.zeros(27), {}

    def step(self, action):
        return np.zeros(27), -1.0, False, False, {"outcome": None}


def test_world_logger_on_an_env_without_physics_degrades_to_summaries(tmp_path: Path) -> None:
    from tasks.rerun_world import WorldLogger

    rec = make_recorder("robot.rrd", run_dir=tmp_path, every=1, world_logger=WorldLogger())
    with pytest.warns(RuntimeWarning, match="world is not drawn"):
        _drive(rec, _RobotLikeEnv(), trials=2, actions=2, config={"setup": "iv", "seed": 1})
    data = read(tmp_path / "robot.rrd")
    assert not any(e.startswith("world") for e in data)
    trials, _ = series(data["curves/iv/seed1/success_rate"], "Scalars:scalars", "trial")
    assert list(trials) == [0, 1]


def test_recorder_without_world_logger_records_curves_only(tmp_path: Path, scoring_env) -> None:
    rec = make_recorder(str(tmp_path / "abs" / "curves.rrd"), run_dir=tmp_path / "elsewhere", every=1)
    _drive(rec, scoring_env, trials=2, actions=1, config={"setup": "i", "seed": 0})
    data = read(tmp_path / "abs" / "curves.rrd")
    assert not any(e.startswith("world") for e in data)
    assert "curves/i/seed0/success_rate" in data
    assert "experiment/training/n_actions" in data


def test_run_experiment_with_the_recorder(tmp_path: Path) -> None:
    from imitq import experiment
    from imitq.agent import AgentConfig
    from imitq.cli import soccer_state_spec
    from tasks.rerun_world import WorldLogger

    run_dir = tmp_path / "run"
    cfg = experiment.ExperimentConfig(agent=AgentConfig(setup="i"), trials=2, seed=0, max_steps=2)
    rec = make_recorder("run.rrd", run_dir=run_dir, every=1, world_logger=WorldLogger())
    experiment.run_experiment(cfg, run_dir, soccer_state_spec(), callbacks=[rec])
    data = read(run_dir / "run.rrd")
    _, n_actions = series(data["experiment/scoring/n_actions"], "Scalars:scalars", "trial")
    with open(run_dir / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["actions"]) for r in rows if r["kind"] == "scoring"] == n_actions
    _, rate = series(data["curves/i/seed0/success_rate"], "Scalars:scalars", "trial")
    np.testing.assert_allclose(rate, [float(r["success_rate"]) for r in rows if r["kind"] == "scoring"], rtol=1e-5)
    t, _ = series(data["world/ball"], "episode", "episode")
    assert sorted(set(t.astype(int))) == [0, 1, 2, 3]
    # Every episode drawn in full from its reset state, though the hook runs before each reset: 25 Hz, 2 actions.
    episodes, counts = np.unique(t.astype(int), return_counts=True)
    assert list(counts) == [1 + 2 * 90] * 4
    t_ball, ball = series(data["world/ball"], "Transform3D:translation", "episode")
    assert np.ptp(np.array(ball)[:, :2], axis=0).max() > 0.05, "balls of different situations"
    # The world was drawn for every action the learner took.
    _, labels = series(data["action"], "TextLog:text", "sim_time")
    assert len(labels) == sum(int(r["actions"]) for r in rows)


def test_a_resumed_run_draws_the_same_trials_and_plays_after_the_earlier_part(tmp_path: Path) -> None:
    from imitq import experiment
    from imitq.agent import AgentConfig
    from imitq.cli import soccer_state_spec
    from tasks.rerun_world import WorldLogger

    run_dir = tmp_path / "run"

    def run(trials: int, resume: bool) -> None:
        cfg = experiment.ExperimentConfig(agent=AgentConfig(setup="i"), trials=trials, seed=0, max_steps=2)
        rec = make_recorder("run.rrd", run_dir=run_dir, every=2, world_logger=WorldLogger())
        experiment.run_experiment(cfg, run_dir, soccer_state_spec(), callbacks=[rec], resume=resume)

    run(1, False)
    run(3, True)  # trials 1 and 2, into run.part1.rrd
    t0, ep0 = series(read(run_dir / "run.rrd")["world/ball"], "episode", "sim_time")
    t1, ep1 = series(read(run_dir / "run.part1.rrd")["world/ball"], "episode", "sim_time")
    # every 2nd trial of each kind, counted over the whole run: trial 0, then trial 2 (episodes 4, 5), not trial 1
    assert sorted(set(ep0)) == [0, 1] and sorted(set(ep1)) == [4, 5]
    assert t1.min() > t0.max()  # both parts share the run's recording id: the second plays after the first
    a0, _ = series(read(run_dir / "run.rrd")["action"], "TextLog:text", "action")
    a1, _ = series(read(run_dir / "run.part1.rrd")["action"], "TextLog:text", "action")
    assert a1.min() > a0.max()


def test_a_run_resumed_after_an_interrupted_trial_plays_after_all_it_drew(tmp_path: Path) -> None:
    """Ctrl-C in the middle of a trial: its drawn training episode is in run.rrd but not in metrics.csv, and the
    resumed part, placed after the completed trials alone, had played over it."""
    from imitq import experiment
    from imitq.agent import AgentConfig
    from imitq.callbacks import Callback
    from imitq.cli import soccer_state_spec
    from tasks.rerun_world import WorldLogger

    class CtrlC(Callback):
        def on_episode_start(self, trial: int, kind: str, episode_index: int, env) -> None:
            if trial == 1 and kind == "scoring":
                raise KeyboardInterrupt

    run_dir = tmp_path / "run"
    cfg = experiment.ExperimentConfig(agent=AgentConfig(setup="i"), trials=3, seed=0, max_steps=2)
    rec = make_recorder("run.rrd", run_dir=run_dir, every=1, world_logger=WorldLogger())
    with pytest.raises(KeyboardInterrupt):
        experiment.run_experiment(cfg, run_dir, soccer_state_spec(), callbacks=[rec, CtrlC()])
    rec.close()
    rec = make_recorder("run.rrd", run_dir=run_dir, every=1, world_logger=WorldLogger())
    experiment.run_experiment(cfg, run_dir, soccer_state_spec(), callbacks=[rec], resume=True)
    t0, ep0 = series(read(run_dir / "run.rrd")["world/ball"], "episode", "sim_time")
    t1, _ = series(read(run_dir / "run.part1.rrd")["world/ball"], "episode", "sim_time")
    assert sorted(set(ep0)) == [0, 1, 2]  # trial 1's training episode was drawn before the interruption
    assert t1.min() > t0.max()
    a0, _ = series(read(run_dir / "run.rrd")["action"], "TextLog:text", "action")
    a1, _ = series(read(run_dir / "run.part1.rrd")["action"], "TextLog:text", "action")
    assert a1.min() > a0.max()


# -- curves from finished runs -----------------------------------------------------------------------------------------


def _fake_run(path: Path, setup: str, seed: int, gamma: float, rates: list[float]) -> Path:
    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({"agent": {"setup": setup, "gamma": gamma}, "seed": seed,
                                                  "window": 50, "duration_window": 50}))
    fields = ("trial", "kind", "episode", "situation", "outcome", "return", "actions", "duration_s", "success_rate",
              "mean_success_duration_s")
    with open(path / "metrics.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for trial, rate in enumerate(rates):
            for j, kind in enumerate(("training", "scoring")):
                w.writerow({"trial": trial, "kind": kind, "episode": 2 * trial + j, "situation": trial % 10,
                            "outcome": "success" if rate > 0.5 else "timeout", "return": 900, "actions": 20,
                            "duration_s": 72.0 + trial, "success_rate": rate,
                            "mean_success_duration_s": 70.0 + trial if rate > 0.5 else "nan"})
    return path


def test_log_curves_from_run_folders(tmp_path: Path) -> None:
    runs = [_fake_run(tmp_path / "iv_0", "iv", 0, 0.98, [0.1, 0.6, 0.9]),
            _fake_run(tmp_path / "iv_1", "iv", 1, 0.98, [0.3, 0.4, 1.0]),
            _fake_run(tmp_path / "i_0", "i", 0, 0.98, [0.0, 0.0, 0.02])]
    out = log_curves(runs, tmp_path / "figs" / "curves.rrd")
    data = read(out)
    assert_views_show_data(out, set(data))
    trials, rate = series(data["curves/iv/seed1/success_rate"], "Scalars:scalars", "trial")
    assert list(trials) == [0, 1, 2]
    np.testing.assert_allclose(rate, [0.3, 0.4, 1.0])
    _, mean = series(data["curves/iv/mean/success_rate"], "Scalars:scalars", "trial")
    np.testing.assert_allclose(mean, [0.2, 0.5, 0.95])
    assert "curves/i/mean/success_rate" not in data  # one seed: no mean
    _, dur = series(data["curves/iv/seed0/duration_s"], "Scalars:scalars", "trial")
    np.testing.assert_allclose(dur, [71.0, 72.0])  # the learner's running mean, where there was a success


def test_log_curves_keeps_an_earlier_file(tmp_path: Path) -> None:
    runs = [_fake_run(tmp_path / f"iv_{k}", "iv", k, 0.98, [0.1, 0.6]) for k in range(2)]
    out = log_curves(runs, tmp_path / "curves.rrd")
    before = out.read_bytes()
    with pytest.raises(FileExistsError, match="curves.rrd already exists and is not overwritten"):
        log_curves(runs[:1], out)
    assert out.read_bytes() == before and [p.name for p in tmp_path.iterdir() if p.is_file()] == ["curves.rrd"]


def test_log_curves_tells_gammas_apart(tmp_path: Path) -> None:
    runs = [_fake_run(tmp_path / f"g{g}", "iv", 0, g, [0.5, 0.7]) for g in (0.97, 1.0)]
    data = read(log_curves(runs, tmp_path / "gamma.rrd"))
    assert {"curves/iv_gamma0.97/seed0/success_rate", "curves/iv_gamma1.0/seed0/success_rate"} <= set(data)


def test_log_curves_refuses_two_runs_of_one_setup_and_seed(tmp_path: Path) -> None:
    """Two presets' seed-0 runs had been merged into one series (trials 0-2 and 0-4 interleaved) and the setup's
    mean had counted seed 0 twice, without a word."""
    a = _fake_run(tmp_path / "paper" / "iv_s0", "iv", 0, 0.98, [0.1, 0.6])
    b = _fake_run(tmp_path / "other" / "iv_s0", "iv", 0, 0.98, [0.0, 0.2, 0.4])
    c = _fake_run(tmp_path / "paper" / "iv_s1", "iv", 1, 0.98, [0.3, 0.5])
    with pytest.raises(ValueError, match=f"runs {a} and {b} are both iv seed0: give log_curves one run per setup"):
        log_curves([a, c, b], tmp_path / "c.rrd")
    assert not (tmp_path / "c.rrd").exists()


def test_log_curves_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no metrics.csv"):
        log_curves([tmp_path], tmp_path / "c.rrd")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "metrics.csv").write_text("trial,kind\n0,scoring\n")
    with pytest.raises(ValueError, match=r"metrics.csv: missing column\(s\) duration_s, outcome, success_rate"):
        log_curves([bad], tmp_path / "c.rrd")
    run = _fake_run(tmp_path / "ok", "i", 0, 0.98, [0.1])
    with pytest.raises(ValueError, match="writes an .rrd file"):
        log_curves([run], tmp_path / "c.png")
    with pytest.raises(ValueError, match="at least one run folder"):
        log_curves([], tmp_path / "c.rrd")
    (run / "metrics.csv").write_text("trial,kind,outcome,duration_s,success_rate\nx,scoring,success,1,0.1\n")
    with pytest.raises(ValueError, match="line 2"):
        log_curves([run], tmp_path / "c.rrd")


def test_series_name_reads_nested_configs() -> None:
    assert recording.series_name({"agent": {"setup": "iii"}, "seed": 4}) == ("iii", "seed4")
    assert recording.series_name({"setup": "ii", "seed": 0}) == ("ii", "seed0")
    assert recording.series_name(None) == ("run", "seed_")
    assert math.isnan(recording._float(""))


# -- through the imitq command line ------------------------------------------------------------------------------------


def test_imitq_evaluate_with_rerun_and_view_errors(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from imitq import cli
    out = tmp_path / "eval"
    code = cli.main(["evaluate", "--policy", "handcoded", "--episodes", "1", "--out", str(out), "--rerun", "ev.rrd",
                     "--rerun-every", "1", "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    data = read(out / "ev.rrd")
    (outcome,) = series(data["experiment/evaluate/outcome"], "TextLog:text", "episode")[1]
    assert outcome == result["results"][0]["outcome"]
    _, labels = series(data["action"], "TextLog:text", "sim_time")
    assert len(labels) == result["results"][0]["actions"]
    # An evaluation learns nothing: no learning curves, and the file's one blueprint, sent once the recorder knows the
    # command, has no empty plot waiting for them.
    assert not [e for e in data if e.startswith("curves")]
    assert not any("curves" in r for _, rules in view_queries(out / "ev.rrd") for r in rules)
    assert_views_show_data(out / "ev.rrd", set(data))  # and the evaluation's own summaries and config are shown
    assert cli.main(["view", str(tmp_path / "missing.rrd")]) == 2
    assert "no such recording" in capsys.readouterr().err
    assert cli.main(["evaluate", "--policy", "handcoded", "--episodes", "1", "--out", str(out), "--rerun", "ev.txt"]) == 2
    assert "unknown rerun target" in capsys.readouterr().err


@pytest.mark.slow
def test_serve_binds_loopback_only_and_stops(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`serve` starts the rerun server binary on 127.0.0.1 and stops it with the recorder (slow: a 300 MB binary)."""
    import socket

    monkeypatch.setenv("HOME", str(tmp_path / "server_home"))  # the server binary writes analytics config: keep it here
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "server_home" / ".config"))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "server_home" / ".local" / "share"))
    rec = make_recorder("serve", run_dir=tmp_path)
    try:
        server = rec.server
        assert server is not None and server.poll() is None
        port = int(rec.description.split("127.0.0.1:")[1].split("/")[0])
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass
        with open("/proc/net/tcp") as fh:  # listening sockets of this port: local address must be 127.0.0.1
            listening = [line.split()[1] for line in fh.readlines()[1:] if line.split()[3] == "0A"]
        assert f"0100007F:{port:04X}" in listening and f"00000000:{port:04X}" not in listening
        rec.on_run_start({"setup": "i", "seed": 0}, tmp_path)
    finally:
        rec.on_run_end()
    assert server.poll() is not None, "the server must stop with the recorder"


def test_two_teach_commands_into_one_folder_are_two_recordings(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """The same teach command twice (a redone teaching replaces the dataset): the second recording goes to
    teach.part1.rrd and must not merge into the first in the viewer, yet repeating it in a fresh folder repeats it."""
    from imitq import cli

    def teach(folder: Path) -> None:
        argv = ["-q", "teach", "--episodes", "1", "--seed", "0", "--out", str(folder / "teacher"), "--rerun",
                "teach.rrd", "--rerun-every", "1"]
        assert cli.main(argv) == 0, capsys.readouterr().err

    def rid(path: Path) -> str:
        (store,) = RrdReader(path).recordings()
        return store.recording_id

    teach(tmp_path / "a")
    teach(tmp_path / "a")
    first, second = rid(tmp_path / "a" / "teach.rrd"), rid(tmp_path / "a" / "teach.part1.rrd")
    assert first != second
    # The id is derived, not drawn: the same command into a fresh folder of the same name gives the same recording.
    (tmp_path / "a").rename(tmp_path / "old")
    teach(tmp_path / "a")
    assert rid(tmp_path / "a" / "teach.rrd") == first
