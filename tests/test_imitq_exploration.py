"""The count-based exploration bonus (imitq.exploration): exact counts, symmetry, the learned rewards, resume, a toy."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np
import pytest

from imitq.agent import Agent, setup_config
from imitq.experiment import ExperimentConfig, run_experiment
from imitq.exploration import CountBonusAgent, VisitCounts, make_agent
from imitq.replay import EncodedEpisode, reverse_replay

sys.path.insert(0, str(Path(__file__).parent))
from test_imitq_q import N, onehot_q  # noqa: E402
from test_imitq_toys import GridSoccerEnv, grid_spec  # noqa: E402

SPEC = grid_spec()


def test_onehot_pseudo_counts_are_exact_visit_counts():
    q = onehot_q()
    visits = VisitCounts(q)
    rng = np.random.default_rng(3)
    tally = np.zeros((N, 4))
    for _ in range(300):
        x, a = int(rng.integers(N)), int(rng.integers(4))
        visits.add(q.encode(np.array([float(x)])), 0, a)
        tally[x, a] += 1
    enc = q.encode(np.arange(N, dtype=float)[:, None])
    for a in range(4):
        np.testing.assert_allclose(visits.counts(enc, np.arange(N), np.full(N, a)), tally[:, a], atol=1e-12)
        np.testing.assert_allclose(visits.bonus(6.0, enc, np.arange(N), np.full(N, a)), 6.0 / np.sqrt(tally[:, a] + 1))
    assert tally.min() > 0 and tally.max() > tally.min()  # so the comparison is between different counts


def test_pseudo_counts_keep_the_mirror_symmetry():
    agent = CountBonusAgent(SPEC, setup_config("i", count_bonus=1.0), (), seed=0)
    q, visits = agent.q, agent.visits
    rng = np.random.default_rng(0)
    states = rng.uniform(SPEC.low, SPEC.high, (40, SPEC.dim))
    for s in states[:20]:
        visits.add(q.encode(s), 0, int(rng.integers(4)))
    enc, mir = q.encode(states), q.encode(SPEC.mirror(states))
    t = np.arange(len(states))
    n = {a: visits.counts(enc, t, np.full(len(t), a)) for a in range(4)}
    m = {a: visits.counts(mir, t, np.full(len(t), a)) for a in range(4)}
    np.testing.assert_allclose(n[3], m[2], rtol=1e-12)  # turn_left in s is turn_right in mirror(s)
    np.testing.assert_allclose(n[0], m[0], rtol=1e-12)  # forward and backward: one half-space
    np.testing.assert_allclose(n[1], m[1], rtol=1e-12)
    assert n[2].max() > 0 and not np.allclose(n[2], n[3])


def test_the_factory_gives_the_papers_agent_unless_a_bonus_is_asked_for():
    assert type(make_agent(SPEC, setup_config("iii"), ())) is Agent
    assert type(make_agent(SPEC, setup_config("iii", count_bonus=2.0), ())) is CountBonusAgent
    with pytest.raises(ValueError, match="count_bonus must be a finite number >= 0"):
        setup_config("iii", count_bonus=-1.0)
    with pytest.raises(ValueError, match="count_bonus > 0"):
        CountBonusAgent(SPEC, setup_config("iii"), ())


def _chain_agent(setup: str, beta: float) -> Agent:
    cfg = setup_config(setup, eta=1.0, symmetry=False, count_bonus=beta)
    return make_agent(onehot_q().spec, cfg, ()) if beta == 0 else CountBonusAgent(onehot_q().spec, cfg, (), q=onehot_q())


def test_the_agent_learns_the_reward_plus_the_bonus_online_and_in_replay():
    # online, one-hot, eta 1: a terminal transition sets Q(s, a) to its target exactly; the visit is counted first
    agent = _chain_agent("i", 4.0)
    agent.begin_episode(np.array([2.0]))
    agent.observe(1, -1.0, np.array([1.0]), True)
    assert agent.q.q_values(np.array([2.0]))[1] == pytest.approx(-1.0 + 4.0 / np.sqrt(2.0), abs=1e-12)
    # replay: setup iii's after-episode replay equals a by-hand replay with the rewards plus the current bonus
    xs, acts = [0.0, 1.0, 2.0, 1.0, 2.0, 3.0], [0, 0, 1, 0, 0]
    learner, by_hand = _chain_agent("iii", 4.0), _chain_agent("i", 4.0)  # i: the same online updates, no replay
    for a_ in (learner, by_hand):
        a_.begin_episode(np.array([xs[0]]))
        for t, a in enumerate(acts):
            a_.observe(a, -1.0, np.array([xs[t + 1]]), False)
    ep = learner.end_episode(False, "timeout")
    by_hand.end_episode(False, "timeout")
    assert np.array_equal(ep.rewards, np.full(5, -1.0))  # the episode keeps the environment's rewards
    item = EncodedEpisode.build(ep, by_hand.q)
    plain = by_hand.q.W.copy()
    bonus = by_hand.visits.bonus(4.0, item.enc, np.arange(len(ep)), ep.actions)
    reverse_replay(by_hand.q, item, by_hand.config.gamma, 1.0, rewards=ep.rewards + bonus)
    np.testing.assert_allclose(learner.q.W, by_hand.q.W, rtol=0, atol=1e-12)
    assert not np.allclose(plain, by_hand.q.W)
    assert bonus[1] < bonus[0]  # state 1 forward was taken twice


def _run(tmp: Path, seed: int, trials: int, resume: bool = False, **kw) -> tuple[list[dict], np.ndarray]:
    cfg = ExperimentConfig(agent=setup_config("iii", **kw), trials=trials, seed=seed)
    run_experiment(cfg, tmp, SPEC, train_env=GridSoccerEnv("training"), test_env=GridSoccerEnv("scoring"),
                   resume=resume)
    with open(tmp / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    with np.load(tmp / "policy.npz") as z:
        return rows, z["W"]


def test_a_count_bonus_run_resumes_bit_for_bit(tmp_path):
    whole = _run(tmp_path / "a", 0, 4, count_bonus=5.0)
    _run(tmp_path / "b", 0, 2, count_bonus=5.0)
    resumed = _run(tmp_path / "b", 0, 4, resume=True, count_bonus=5.0)
    assert whole[0] == resumed[0]
    np.testing.assert_array_equal(whole[1], resumed[1])
    agent = CountBonusAgent(SPEC, setup_config("iii", count_bonus=5.0), (), seed=0)
    arrays, meta = agent.state_dict()
    del arrays["visit_counts"]
    with pytest.raises(ValueError, match="no visit counts"):
        agent.load_state_dict(arrays, meta)


def test_the_bonus_changes_what_the_agent_learns_and_zero_is_the_papers_agent(tmp_path):
    paper, zero = _run(tmp_path / "paper", 1, 6), _run(tmp_path / "zero", 1, 6, count_bonus=0.0)
    bonus = _run(tmp_path / "bonus", 1, 6, count_bonus=5.0)
    assert paper[0] == zero[0]
    np.testing.assert_array_equal(paper[1], zero[1])
    assert not np.array_equal(paper[1], bonus[1])


@pytest.mark.parametrize("seed", [0, 1, 6])
def test_the_bonus_finds_the_goal_where_the_papers_iii_does_not(tmp_path, seed):
    """On the toy grid, seeds where the greedy setup iii scores no goal in 20 trials; with the bonus they score."""
    goals = {}
    for name, kw in (("paper", {}), ("bonus", {"count_bonus": 5.0})):
        rows, _ = _run(tmp_path / name, seed, 20, **kw)
        goals[name] = sum(r["outcome"] == "success" for r in rows if r["kind"] == "scoring")
    assert goals["paper"] == 0 and goals["bonus"] >= 3, goals
