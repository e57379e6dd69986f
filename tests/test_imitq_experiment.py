"""Setups i-iv, the experiment protocol, determinism, resume and the callback hook, on the toy grid soccer."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import dm_env
import numpy as np
import pytest
from dm_env import specs

from imitq.agent import Agent, build_q, setup_config
from imitq.callbacks import Callback
from imitq.envs import adapt
from imitq.experiment import ExperimentConfig, run_episode, run_experiment
from imitq.features import FeatureSet
from imitq.q import ActionMap, LinearQ
from imitq.replay import EncodedEpisode, Episode, reverse_replay

sys.path.insert(0, str(Path(__file__).parent))
from test_imitq_toys import GridSoccerEnv, PlannerTeacher, chain_spec, grid_spec, grid_state, planner_episodes  # noqa: E402

from tests.conftest import metrics_rows, policy_weights  # noqa: E402

SPEC = grid_spec()


@pytest.fixture(scope="module")
def teacher_episodes():
    return planner_episodes(36)


def run(tmp: Path, setup: str, trials: int, teacher, seed: int = 0, resume: bool = False, callbacks=(), **agent_kw):
    cfg = ExperimentConfig(agent=setup_config(setup, **agent_kw), trials=trials, seed=seed)
    return run_experiment(cfg, tmp, SPEC, train_env=GridSoccerEnv("training"), test_env=GridSoccerEnv("scoring"),
                          teacher=teacher, callbacks=callbacks, resume=resume)


def test_setups_match_the_paper():
    assert setup_config("i").gamma == 0.98 and setup_config("i").eta == 0.2 and setup_config("i").epsilon == 0.0
    assert setup_config("ii").replay_teacher and not setup_config("ii").replay_own
    assert setup_config("iii").replay_own and not setup_config("iii").needs_teacher
    iv = setup_config("iv")
    assert iv.replay_own and iv.prefill_teacher and not iv.replay_teacher
    with pytest.raises(ValueError, match="setup must be one of"):
        setup_config("v")
    with pytest.raises(ValueError, match="gamma"):
        setup_config("i", gamma=1.5)


def test_run_folder_and_protocol(tmp_path, teacher_episodes):
    summary = run(tmp_path, "iv", 4, teacher_episodes)
    assert (tmp_path / "config.json").is_file() and (tmp_path / "policy.json").is_file()
    r = metrics_rows(tmp_path)
    assert [x["kind"] for x in r] == ["training", "scoring"] * 4
    assert [int(x["situation"]) for x in r if x["kind"] == "scoring"] == [0, 1, 2, 3]
    # the success history starts as 50 failures: each goal adds exactly 1/50
    goals = np.cumsum([x["outcome"] == "success" for x in r if x["kind"] == "scoring"])
    np.testing.assert_allclose([float(x["success_rate"]) for x in r if x["kind"] == "scoring"], goals / 50)
    # FIFO memory of 36 prefilled with the teacher: every episode (two per trial) replaces one teacher episode
    assert [int(x["teacher_in_memory"]) for x in r] == [36 - k for k in range(1, 9)]
    assert summary["trials"] == 4 and summary["timing"]["episodes"] == 8
    for x in r:
        assert x["outcome"] in ("success", "failure", "timeout")
        assert float(x["duration_s"]) == pytest.approx(3.6 * int(x["actions"]))


def test_seeded_run_repeats_bit_for_bit(tmp_path, teacher_episodes):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    run(a, "iv", 5, teacher_episodes, seed=3, epsilon=0.2)
    run(b, "iv", 5, teacher_episodes, seed=3, epsilon=0.2)
    run(c, "iv", 5, teacher_episodes, seed=4, epsilon=0.2)
    assert (a / "metrics.csv").read_bytes() == (b / "metrics.csv").read_bytes()
    np.testing.assert_array_equal(policy_weights(a), policy_weights(b))
    assert (a / "metrics.csv").read_bytes() != (c / "metrics.csv").read_bytes()


def test_resume_continues_exactly(tmp_path, teacher_episodes):
    full, part = tmp_path / "full", tmp_path / "part"
    whole = run(full, "iv", 6, teacher_episodes, seed=1, epsilon=0.1)
    run(part, "iv", 3, teacher_episodes, seed=1, epsilon=0.1)
    with pytest.raises(FileExistsError):
        run(part, "iv", 6, teacher_episodes, seed=1, epsilon=0.1)
    s = run(part, "iv", 6, teacher_episodes, seed=1, epsilon=0.1, resume=True)
    assert s["resumed_from_trial"] == 3
    assert s["replayed_transitions"] == whole["replayed_transitions"] > 0  # counted over all six trials
    assert (full / "metrics.csv").read_bytes() == (part / "metrics.csv").read_bytes()
    np.testing.assert_array_equal(policy_weights(full), policy_weights(part))
    with pytest.raises(ValueError, match="differs"):
        run(part, "iv", 6, teacher_episodes, seed=1, epsilon=0.3, resume=True)


def test_a_crash_between_the_two_checkpoint_files_resumes_exactly(tmp_path, teacher_episodes):
    import shutil

    full, three, crashed = tmp_path / "full", tmp_path / "three", tmp_path / "crashed"
    run(full, "iv", 6, teacher_episodes, seed=1, epsilon=0.1)
    run(three, "iv", 3, teacher_episodes, seed=1, epsilon=0.1)
    run(crashed, "iv", 4, teacher_episodes, seed=1, epsilon=0.1)
    # trial 4 wrote its metrics and checkpoint.npz, and the process died before checkpoint.json: that file is
    # still trial 3's (the first three trials are the same in both runs)
    shutil.copy(three / "checkpoint.json", crashed / "checkpoint.json")
    (crashed / "summary.json").unlink()
    s = run(crashed, "iv", 6, teacher_episodes, seed=1, epsilon=0.1, resume=True)
    assert s["resumed_from_trial"] == 4
    assert (full / "metrics.csv").read_bytes() == (crashed / "metrics.csv").read_bytes()
    np.testing.assert_array_equal(policy_weights(full), policy_weights(crashed))


def test_a_resume_that_cannot_continue_names_the_folder(tmp_path, teacher_episodes):
    part = tmp_path / "part"
    run(part, "iv", 3, teacher_episodes, seed=1)
    config = (part / "config.json").read_bytes()
    with pytest.raises(ValueError, match=r"part: cannot resume to 2 trials, the run has done 3 already"):
        run(part, "iv", 2, teacher_episodes, seed=1, resume=True)
    assert (part / "config.json").read_bytes() == config  # the refused resume's trials are not recorded
    (part / "checkpoint.npz").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(ValueError, match=r"part: cannot resume, unreadable checkpoint or metrics"):
        run(part, "iv", 6, teacher_episodes, seed=1, resume=True)
    few = tmp_path / "few"  # its memory holds teacher episodes 2-35, which a 2-episode teacher set does not have
    run(few, "iv", 1, teacher_episodes, seed=1)
    with pytest.raises(ValueError, match=r"few/config.json: cannot resume, the configuration differs in teacher_data "
                                         r"\(the teacher dataset changed since the run began"):
        run(few, "iv", 2, teacher_episodes[:2], seed=1, resume=True)
    # a folder from before the teacher's digest was recorded: the checkpoint itself is what does not fit
    cfg = json.loads((few / "config.json").read_text())
    del cfg["teacher_digest"]
    (few / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match=r"few: cannot resume, the checkpoint does not fit this run's agent or teacher"):
        run(few, "iv", 2, teacher_episodes[:2], seed=1, resume=True)


def _cut(text: str) -> str:
    return text[:-30]


def _without_trial_1(text: str) -> str:
    lines = text.splitlines(keepends=True)
    return "".join(lines[:3] + lines[5:])  # the header, trial 0's two rows, then trial 2's


def _trial_0_twice(text: str) -> str:
    lines = text.splitlines(keepends=True)
    return "".join(lines[:3] + lines[1:3] + lines[5:])


@pytest.mark.parametrize("damage,match", [
    (_cut, r"metrics.csv row 6: \w+ is not a number|metrics.csv row 6 is incomplete"),
    (_without_trial_1, "metrics.csv holds 4 episodes of the 6 the checkpoint's 3 trials played"),
    (lambda text: "", "metrics.csv holds 0 episodes of the 6"),
    (_trial_0_twice, r"metrics.csv row 3 is not episode 2 \(trial 1, training\)"),
])
def test_a_resume_refuses_metrics_that_are_not_the_checkpoint_s_trials(tmp_path, teacher_episodes, damage, match):
    """A resume carries the finished trials' rows on: a damaged metrics.csv would become the finished run's."""
    part = tmp_path / "part"
    run(part, "iv", 3, teacher_episodes, seed=1)
    metrics = part / "metrics.csv"
    metrics.write_text(damage(metrics.read_text()))
    damaged = metrics.read_bytes()
    with pytest.raises(ValueError, match=r"part: cannot resume, unreadable checkpoint or metrics \(" + match):
        run(part, "iv", 6, teacher_episodes, seed=1, resume=True)
    assert metrics.read_bytes() == damaged  # refused before anything is written


def test_a_setup_without_a_teacher_records_none_whatever_it_is_given(tmp_path):
    # a grid hands every run its teacher dataset: a setup-i run's config.json must not name it
    cfg = ExperimentConfig(agent=setup_config("i"), trials=1, teacher_data="logs/teacher")
    assert cfg.teacher_data is None
    assert ExperimentConfig(agent=setup_config("iv"), trials=1, teacher_data="logs/teacher").teacher_data == "logs/teacher"
    run(tmp_path, "i", 1, ())
    data = json.loads((tmp_path / "config.json").read_text())
    data["teacher_data"] = "logs/teacher"  # a folder written before: still resumes, and says nothing of a teacher
    (tmp_path / "config.json").write_text(json.dumps(data))
    run(tmp_path, "i", 2, (), resume=True)
    assert json.loads((tmp_path / "config.json").read_text())["teacher_data"] is None


@pytest.mark.parametrize("config, says", [("[]", "expected a JSON object, got list"), ("{}", "no field 'agent'"),
                                          ('{"agent"', "Expecting")])
def test_a_damaged_config_is_named_on_resume(tmp_path, teacher_episodes, config, says):
    run(tmp_path, "iv", 1, teacher_episodes)
    (tmp_path / "config.json").write_text(config)
    with pytest.raises(ValueError, match=rf"config.json: unreadable run configuration \({says}"):
        run(tmp_path, "iv", 2, teacher_episodes, resume=True)
    assert (tmp_path / "config.json").read_text() == config


def test_resuming_a_finished_run_keeps_its_summary_and_writes_a_lost_policy_again(tmp_path, teacher_episodes):
    first = run(tmp_path, "iv", 2, teacher_episodes)
    summary = (tmp_path / "summary.json").read_bytes()
    assert run(tmp_path, "iv", 2, teacher_episodes, resume=True) == first  # its timing is the run's, not zeros
    assert (tmp_path / "summary.json").read_bytes() == summary
    weights = policy_weights(tmp_path)
    (tmp_path / "policy.json").unlink()
    assert run(tmp_path, "iv", 2, teacher_episodes, resume=True)["resumed_from_trial"] == 2  # no trial played again
    np.testing.assert_array_equal(policy_weights(tmp_path), weights)


def test_a_resume_removes_the_temporary_files_a_killed_run_left(tmp_path, teacher_episodes):
    run(tmp_path, "iv", 1, teacher_episodes)
    left = [tmp_path / ".metrics.0123456789ab.tmp.csv", tmp_path / ".checkpoint.abcdef012345.tmp.npz"]
    kept = [tmp_path / ".notes", tmp_path / ".metrics.mine.tmp.csv", tmp_path / "metrics.0123456789ab.tmp.csv"]
    for f in left + kept:
        f.write_text("x")
    run(tmp_path, "iv", 2, teacher_episodes, resume=True)
    assert not any(f.exists() for f in left) and all(f.exists() for f in kept)


def test_a_resume_without_config_or_checkpoint_is_refused_unless_only_trial_0_would_repeat(tmp_path, teacher_episodes):
    no_config, no_checkpoint, first, whole = (tmp_path / n for n in ("no_config", "no_checkpoint", "first", "whole"))
    for folder in (no_config, no_checkpoint):
        run(folder, "iv", 3, teacher_episodes, seed=1)
    # without config.json nothing says what the checkpoint was trained under: another gamma would go on from it
    (no_config / "config.json").unlink()
    with pytest.raises(ValueError, match=r"no_config: cannot resume, the checkpoint has no config.json beside it"):
        run(no_config, "iv", 6, teacher_episodes, seed=1, gamma=0.5, resume=True)
    assert not (no_config / "config.json").exists()
    # three trials played and their checkpoint gone: a resume would play them all again
    for name in ("checkpoint.npz", "checkpoint.json"):
        (no_checkpoint / name).unlink()
    with pytest.raises(ValueError, match=r"no_checkpoint: cannot resume, its checkpoint is missing"):
        run(no_checkpoint, "iv", 6, teacher_episodes, seed=1, resume=True)
    (no_checkpoint / "metrics.csv").write_bytes(b"\xff\xfe not text")  # unreadable: not taken for "nothing played"
    with pytest.raises(ValueError, match=r"no_checkpoint: cannot resume, its checkpoint is missing"):
        run(no_checkpoint, "iv", 6, teacher_episodes, seed=1, resume=True)
    # a crash before the first checkpoint leaves trial 0's rows only (metrics come first): that trial is played again
    run(first, "iv", 1, teacher_episodes, seed=1)
    for name in ("checkpoint.npz", "checkpoint.json", "summary.json"):
        (first / name).unlink()
    assert run(first, "iv", 3, teacher_episodes, seed=1, resume=True)["resumed_from_trial"] == 0
    run(whole, "iv", 3, teacher_episodes, seed=1)
    assert (first / "metrics.csv").read_bytes() == (whole / "metrics.csv").read_bytes()


def test_a_run_whose_teacher_data_cannot_be_read_writes_nothing(tmp_path, teacher_episodes):
    """A failed start leaves no config.json: the corrected command's --resume would refuse it as another
    configuration (one that differs in teacher_data)."""
    from imitq.dataset import TeacherDataError

    cfg = ExperimentConfig(agent=setup_config("iv"), trials=1, teacher_data=str(tmp_path / "nope"))
    envs = {"train_env": GridSoccerEnv("training"), "test_env": GridSoccerEnv("scoring")}
    with pytest.raises(TeacherDataError, match="teacher dataset not found"):
        run_experiment(cfg, tmp_path / "run", SPEC, **envs)
    assert not (tmp_path / "run").exists()
    (tmp_path / "kept").mkdir()  # a folder that was there already stays, as empty as it was
    with pytest.raises(TeacherDataError):
        run_experiment(cfg, tmp_path / "kept", SPEC, resume=True, **envs)
    assert list((tmp_path / "kept").iterdir()) == []


def test_a_grid_does_not_reuse_a_folder_that_holds_another_configuration(tmp_path):
    from imitq.experiment import run_job

    cfg = ExperimentConfig(agent=setup_config("i"), trials=2)
    job = {"config": cfg.to_json(), "run_dir": str(tmp_path), "spec": SPEC.to_json()}
    other = ExperimentConfig(agent=setup_config("i", eta=0.05), trials=2)
    (tmp_path / "config.json").write_text(json.dumps(other.to_json()))
    (tmp_path / "summary.json").write_text(json.dumps({"trials": 2}))
    with pytest.raises(ValueError, match=r"holds a run whose configuration differs in agent\.eta \(0\.05 in the "
                                         r"folder, 0\.2 asked\); give the grid"):
        run_job(job)
    (tmp_path / "config.json").write_text(json.dumps(cfg.to_json()))  # the same configuration: finished, skipped
    assert run_job(job)["skipped"]


@pytest.mark.parametrize("summary", ["[1, 2]", '{"trials": 2, "set', ""])
def test_a_grid_run_whose_summary_is_damaged_writes_it_again_from_its_checkpoint(tmp_path, summary):
    from imitq.experiment import run_job

    run(tmp_path, "iii", 2, ())  # the grid world's run; the job below plays no trial, so its envs are never stepped
    cfg = ExperimentConfig(agent=setup_config("iii"), trials=2)
    job = {"config": cfg.to_json(), "run_dir": str(tmp_path), "spec": SPEC.to_json()}
    metrics = (tmp_path / "metrics.csv").read_bytes()
    (tmp_path / "summary.json").write_text(summary)
    again = run_job(job)
    assert not again.get("skipped") and again["resumed_from_trial"] == 2  # no trial played again
    assert json.loads((tmp_path / "summary.json").read_text())["trials"] == 2
    assert (tmp_path / "metrics.csv").read_bytes() == metrics


def test_a_robot_run_is_not_resumed_in_the_simulation_nor_the_reverse(tmp_path):
    envs = {"train_env": GridSoccerEnv("training"), "test_env": GridSoccerEnv("scoring")}
    robot = ExperimentConfig(agent=setup_config("i"), trials=1, robot=True)  # the envs stand in for the robot's
    run_experiment(robot, tmp_path / "r", SPEC, **envs)
    sim = ExperimentConfig(agent=setup_config("i"), trials=2)
    with pytest.raises(ValueError, match=r"cannot resume, the configuration differs in robot \(True in the folder, "
                                         r"False asked\)"):
        run_experiment(sim, tmp_path / "r", SPEC, resume=True, **envs)
    run_experiment(sim, tmp_path / "s", SPEC, **envs)
    with pytest.raises(ValueError, match=r"differs in robot \(False in the folder, True asked\)"):
        run_experiment(ExperimentConfig(agent=setup_config("i"), trials=2, robot=True), tmp_path / "s", SPEC,
                       resume=True, **envs)
    with pytest.raises(ValueError, match="says the run is on a robot: pass its train_env and test_env"):
        run_experiment(robot, tmp_path / "n", SPEC)  # nothing to run it on but the simulation's ids
    # A folder written before the field: where it ran is unknown, so it resumes either way.
    cfg = json.loads((tmp_path / "r" / "config.json").read_text())
    del cfg["robot"]
    (tmp_path / "r" / "config.json").write_text(json.dumps(cfg))
    assert run_experiment(sim, tmp_path / "r", SPEC, resume=True, **envs)["resumed_from_trial"] == 1


def test_replay_counts_per_setup(teacher_episodes):
    env = adapt(GridSoccerEnv("training"))
    teacher_len = sum(len(e) for e in teacher_episodes)
    for setup in ("i", "ii", "iii", "iv"):
        agent = Agent(SPEC, setup_config(setup), teacher_episodes, seed=0)
        lengths = []
        for k in range(3):
            r = run_episode(env, lambda s, ag=agent: ag.act(), seed=k, on_begin=agent.begin_episode,
                            on_transition=agent.observe)
            agent.end_episode(r.episode.terminal, r.outcome)
            lengths.append(len(r.episode))
        own = sum(np.cumsum(lengths))  # own memory replayed after each episode: 1, then 2, then 3 episodes
        expected = {"i": 0, "ii": 3 * teacher_len, "iii": own,
                    "iv": own + sum(sum(len(e) for e in teacher_episodes[k + 1:]) for k in range(3))}[setup]
        assert agent.replayed_transitions == expected, setup


def test_ii_and_iv_learn_from_the_same_first_36_episodes_of_a_larger_teacher_set():
    episodes = planner_episodes(40)
    ii, iv = (Agent(SPEC, setup_config(s), episodes, seed=0) for s in ("ii", "iv"))
    assert [t.episode for t in ii.teacher] == episodes[:36]
    assert [t.episode for t in iv.memory] == episodes[:36]


def test_setup_ii_replays_every_teacher_episode_reversed_in_dataset_order_after_each_episode():
    # Setup ii's after-episode step is, exactly, one reversed replay of each teacher episode, first to last (§5, §7.1),
    # and nothing of its own.
    episodes = planner_episodes(5)
    agent = Agent(SPEC, setup_config("ii"), episodes, seed=0)
    rng = np.random.default_rng(3)
    agent.q.W[...] = rng.normal(size=agent.q.W.shape)
    in_order, reversed_order = (build_q(SPEC, setup_config("ii")) for _ in range(2))
    in_order.W[...] = reversed_order.W[...] = agent.q.W
    own = Episode(rng.uniform(SPEC.low, SPEC.high, (4, SPEC.dim)), [0, 1, 2], [-1.0, -1.0, 999.0], True)
    agent.after_episode(EncodedEpisode.build(own, agent.q))
    for t in agent.teacher:
        reverse_replay(in_order, t, agent.config.gamma, agent.config.eta)
    for t in reversed(agent.teacher):
        reverse_replay(reversed_order, t, agent.config.gamma, agent.config.eta)
    np.testing.assert_array_equal(agent.q.W, in_order.W)
    assert not np.allclose(agent.q.W, reversed_order.W)  # the order matters, so the check above tells them apart
    assert len(agent.memory) == 0


def test_callbacks_are_called(tmp_path, teacher_episodes):
    class Rec(Callback):
        def __init__(self):
            self.calls = []

        def on_run_start(self, config, run_dir):
            self.calls.append(("start", config["agent"]["setup"]))

        def on_episode_start(self, trial, kind, episode_index, env):
            self.calls.append(("ep", trial, kind, episode_index))

        def on_step(self, env, action, reward, info):
            self.calls.append(("step",))

        def on_episode_end(self, trial, kind, episode_index, outcome, ret, n, duration, rate):
            self.calls.append(("end", kind, outcome, n))

        def on_run_end(self):
            self.calls.append(("done",))

    class OnlyEnd(Callback):  # the base class's hooks do nothing: only on_run_end is overridden
        def __init__(self):
            self.n = 0

        def on_run_end(self):
            self.n += 1

    rec, only = Rec(), OnlyEnd()
    run(tmp_path, "ii", 2, teacher_episodes, callbacks=(rec, only))
    assert rec.calls[0] == ("start", "ii") and rec.calls[-1] == ("done",) and only.n == 1
    eps = [c for c in rec.calls if c[0] == "ep"]
    assert eps == [("ep", 0, "training", 0), ("ep", 0, "scoring", 1), ("ep", 1, "training", 2),
                   ("ep", 1, "scoring", 3)]
    ends = [c for c in rec.calls if c[0] == "end"]
    assert sum(c[3] for c in ends) == sum(1 for c in rec.calls if c[0] == "step")
    with pytest.raises(TypeError, match="Callback"):
        run(tmp_path / "bad", "i", 1, teacher_episodes, callbacks=(object(),))


def test_imitation_and_memory_beat_plain_q_learning_on_the_toy(tmp_path, teacher_episodes):
    rates = {}
    for setup in ("i", "iv"):
        run(tmp_path / setup, setup, 25, teacher_episodes)
        r = metrics_rows(tmp_path / setup)
        rates[setup] = np.mean([x["outcome"] == "success" for x in r if x["kind"] == "scoring"])
    assert rates["iv"] > rates["i"] + 0.2, rates


class DmGrid(dm_env.Environment):
    """The toy behind dm_env (like the robot env): outcome on the env, observation {"state": ...}."""

    def __init__(self, task: str):
        self.g = GridSoccerEnv(task)
        self.outcome = None
        self._n = 0

    def reset(self):
        s, _ = self.g.reset(seed=self._n)
        self._n += 1
        self.outcome = None
        return dm_env.restart({"state": s})

    def step(self, action):
        s, r, term, trunc, info = self.g.step(int(action))
        if term:
            self.outcome = info["outcome"]
            return dm_env.termination(r, {"state": s})
        if trunc:
            self.outcome = "timeout"
            return dm_env.truncation(r, {"state": s})
        return dm_env.transition(r, {"state": s})

    def observation_spec(self):
        return {"state": specs.Array((9,), np.float64)}

    def action_spec(self):
        return specs.DiscreteArray(4)


def test_dm_env_environment_is_accepted(tmp_path, teacher_episodes):
    cfg = ExperimentConfig(agent=setup_config("iv"), trials=3, seed=0, scoring_positions=0)
    s = run_experiment(cfg, tmp_path, SPEC, train_env=DmGrid("training"), test_env=DmGrid("scoring"),
                       teacher=teacher_episodes)
    r = metrics_rows(tmp_path)
    assert len(r) == 6 and s["timing"]["actions"] == sum(int(x["actions"]) for x in r)
    assert {x["outcome"] for x in r} <= {"success", "failure", "timeout"}
    assert json.loads((tmp_path / "config.json").read_text())["scoring_positions"] == 0


def test_teacher_required_for_ii_and_iv(tmp_path):
    with pytest.raises(ValueError, match="teacher"):
        run(tmp_path, "ii", 1, None)


def _by_hand_actions(seed: int, epsilon: float, n: int) -> list[int]:
    """epsilon-greedy draws as the agent must make them, for a Q whose greedy action is 0: with probability epsilon
    an action drawn uniformly from all four."""
    rng = np.random.default_rng(seed)
    return [int(rng.integers(4)) if rng.random() < epsilon else 0 for _ in range(n)]


@pytest.mark.parametrize("epsilon", [0.0, 0.3, 1.0])
def test_epsilon_greedy_explores_uniformly_with_probability_epsilon(epsilon):
    agent = Agent(SPEC, setup_config("i", epsilon=epsilon), (), seed=4)  # zero weights: every action ties, greedy is 0
    agent.begin_episode(np.zeros(SPEC.dim))
    got = [agent.act() for _ in range(400)]
    assert got == _by_hand_actions(4, epsilon, 400)
    counts = np.bincount(got, minlength=4)
    # a random action is the greedy one a quarter of the time
    assert abs(1.0 - counts[0] / 400 - 0.75 * epsilon) < 0.06 and (epsilon < 1.0 or counts.min() > 60)


def test_the_online_update_is_eq4_and_a_terminal_transition_does_not_bootstrap():
    spec = chain_spec()
    q = LinearQ(spec, FeatureSet(spec.low, spec.high, [((0,), 5)]), ActionMap.plain(4), shared=False)  # one-hot 0..5
    q.W[...] = np.random.default_rng(3).normal(size=q.W.shape)
    table = np.stack([q.q_values(np.array([float(x)])) for x in range(6)])
    agent = Agent(spec, setup_config("i", gamma=0.9, eta=0.2), q=q)
    agent.begin_episode(np.array([3.0]))
    for s, a, r, s1, terminal in [(3, 0, -1.0, 4, False), (4, 0, 999.0, 5, True)]:
        agent.observe(a, r, np.array([float(s1)]), terminal)
        target = r if terminal else r + 0.9 * table[s1].max()
        table[s, a] += 0.2 * (target - table[s, a])
    np.testing.assert_allclose(np.stack([q.q_values(np.array([float(x)])) for x in range(6)]), table, rtol=1e-12)


def test_build_q_follows_the_symmetry_and_the_shared_features_switches():
    s = np.random.default_rng(5).uniform(SPEC.low, SPEC.high, (2, SPEC.dim))
    for symmetry in (True, False):
        for shared in (True, False):
            q = build_q(SPEC, setup_config("i", symmetry=symmetry, shared_state_features=shared))
            q.update(q.encode(s), np.array([3]), np.array([10.0]), True, 0.9, 0.2)  # turn_left, from zero weights
            here, mirrored = q.q_values(s[0]), q.q_values(SPEC.mirror(s[0]))
            # the symmetry: turn_right in the mirrored state is turn_left here, one head learns both
            assert (mirrored[2] == here[3]) == symmetry, (symmetry, shared)
            # the shared state-only features: turning moves walk_forward's value too; without them it stays 0
            assert (here[0] != 0.0) == shared, (symmetry, shared)


def test_an_episode_without_actions_does_not_push_a_teacher_episode_out_of_the_memory(teacher_episodes):
    agent = Agent(SPEC, setup_config("iv"), teacher_episodes, seed=0)
    agent.begin_episode(grid_state((1, 0), 0, (2, 0)))
    agent.end_episode(terminal=True, outcome="failure")
    assert len(agent.memory) == 36 and agent.memory.count("teacher") == 36


def test_a_pool_worker_stops_when_its_parent_is_gone_and_the_run_resumes(tmp_path):
    from imitq.experiment import ParentGone, _ParentWatch, run_job

    # a queued job whose parent is gone does nothing at all
    job = {"config": ExperimentConfig(agent=setup_config("i"), trials=1).to_json(), "run_dir": str(tmp_path / "q"),
           "spec": SPEC.to_json(), "parent_pid": os.getppid() + 1_000_000}
    with pytest.raises(ParentGone):
        run_job(job)
    assert not (tmp_path / "q").exists()
    # a running one stops at its next episode (here the parent "dies" after trial 1) and resumes from its checkpoint
    watch = _ParentWatch(os.getppid())

    class Orphan(Callback):
        def on_episode_start(self, trial, *rest):
            if trial == 2:
                watch.parent_pid = -1

    with pytest.raises(ParentGone):
        run(tmp_path / "r", "iii", 4, (), callbacks=[Orphan(), watch])
    assert len(metrics_rows(tmp_path / "r")) == 4  # trials 0 and 1
    run(tmp_path / "r", "iii", 4, (), resume=True)
    run(tmp_path / "whole", "iii", 4, ())
    assert metrics_rows(tmp_path / "r") == metrics_rows(tmp_path / "whole")


def test_the_grid_s_teacher_job_stops_when_its_parent_is_gone(tmp_path, monkeypatch):
    from imitq.experiment import ParentGone
    from imitq.reproduce import record_teacher

    parent = os.getppid()
    job = {"kind": "teacher", "out": str(tmp_path), "episodes": 3, "env_kwargs": {}, "parent_pid": parent + 1_000_000}
    with pytest.raises(ParentGone):  # queued: records nothing
        record_teacher(job)
    assert not (tmp_path / "teacher").exists()
    # running: the parent "dies" once the first attempt has begun (the checks: the job's start, then each attempt's)
    checks = []

    def getppid():
        checks.append(1)
        return parent if len(checks) <= 2 else 1

    monkeypatch.setattr(os, "getppid", getppid)
    with pytest.raises(ParentGone):
        record_teacher({**job, "parent_pid": parent})
    assert len(checks) == 3 and not (tmp_path / "teacher").exists()


def test_a_resumed_recording_that_stopped_for_too_few_successes_gets_attempts_of_its_own():
    from imitq.teaching import Teaching, TeachingError, record_teacher_episodes

    env = GridSoccerEnv("training")
    with pytest.raises(TeachingError):  # 35 attempts, the allowance of 3 episodes, all spent
        record_teacher_episodes(PlannerTeacher(env), env, 3, seed=0, progress=False, max_attempts=35,
                                so_far=Teaching(attempts=35))
    so_far = Teaching(attempts=35)
    assert len(record_teacher_episodes(PlannerTeacher(env), env, 3, seed=0, progress=False, so_far=so_far)) == 3
    assert so_far.attempts > 35


def test_every_seed_stream_of_a_run_is_its_own():
    # The agent's exploration, the situations and the teacher's attempts never share a seed: a run's first 200
    # items of each stream, for a few run seeds, give as many seeds as there are (seed, index, stream) triples.
    from imitq.experiment import AGENT, EVALUATION, SCORING, TEACHER, TRAINING, derive_seed

    streams = (TRAINING, SCORING, AGENT, EVALUATION, TEACHER)
    seeds = [derive_seed(s, k, stream) for s in (0, 1, 2, 100) for k in range(200) for stream in streams]
    assert len(set(seeds)) == len(seeds)
    with pytest.raises(TypeError):
        derive_seed(0, 2)  # the two-part form that padded into (0, 2, TRAINING)


def test_evaluate_names_each_situation_as_metrics_do_and_rounds_the_simulated_time():
    from imitq.experiment import EVALUATION, derive_seed, evaluate_policy

    class FloatClock(GridSoccerEnv):
        """The grid world with a clock summed from 5 ms steps, as MuJoCo's is."""

        def reset(self, *, seed=None, options=None):
            self.clock = 0.0
            return super().reset(seed=seed, options=options)

        def step(self, action):
            obs, reward, terminated, truncated, info = super().step(action)
            for _ in range(720):  # one 3.6 s macro action
                self.clock += 0.005
            return obs, reward, terminated, truncated, {**info, "sim_time": self.clock}

    training = evaluate_policy(FloatClock("training"), lambda s: 0, episodes=2, positions=0, seed=3, max_steps=2)
    assert [r["situation"] for r in training["results"]] == [derive_seed(3, k, EVALUATION) for k in range(2)]
    assert [r["duration_s"] for r in training["results"]] == [7.2, 7.2]  # 7.199999999999... summed
    scoring = evaluate_policy(GridSoccerEnv("scoring"), lambda s: 0, episodes=3, positions=2, seed=3, max_steps=2)
    assert [r["situation"] for r in scoring["results"]] == [0, 1, 0]
