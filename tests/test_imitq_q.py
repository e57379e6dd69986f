"""Linear Q-learning (eq. 1-4), reversed replay (§5) and the mirror symmetry (§6)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from imitq.features import FeatureConfig, FeatureSet, StateSpec
from imitq.q import ActionMap, LinearQ
from imitq.replay import EncodedEpisode, Episode, EpisodeMemory, reverse_replay

sys.path.insert(0, str(Path(__file__).parent))
from test_imitq_toys import grid_spec  # noqa: E402

N = 6  # chain states 0..5


def onehot_q(n: int = N, n_actions: int = 4) -> LinearQ:
    spec = StateSpec(("x",), np.array([0.0]), np.array([n - 1.0]), {"x": (0,)})
    fs = FeatureSet(spec.low, spec.high, [((0,), n - 1)])  # grid points on the integers -> one-hot features
    return LinearQ(spec, fs, ActionMap.plain(n_actions), shared=False)


def chain_step(x: int, a: int) -> tuple[int, float, bool]:
    nx = min(N - 1, x + 1) if a == 0 else max(0, x - 1) if a == 1 else x
    done = nx == N - 1
    return nx, -1.0 + (1000.0 if done else 0.0), done


def tabular_update(Q, s, a, r, s1, term, alpha, gamma):  # noqa: N803
    target = r if term else r + gamma * Q[s1].max()
    Q[s, a] = Q[s, a] + alpha * (target - Q[s, a])


def test_onehot_linear_q_equals_tabular_q_learning_exactly():
    rng = np.random.default_rng(0)
    q = onehot_q()
    q0 = 0.0
    Q = np.full((N, 4), q0)  # noqa: N806
    alpha, gamma = 0.3, 0.9
    for _ in range(300):  # online, random transitions
        s, a = int(rng.integers(0, N - 1)), int(rng.integers(0, 4))
        s1, r, done = chain_step(s, a)
        enc = q.encode(np.array([[s], [s1]], dtype=float))
        q.update(enc, np.array([a]), np.array([r]), done, gamma, alpha)
        tabular_update(Q, s, a, r, s1, done, alpha, gamma)
    for _ in range(20):  # and whole episodes replayed in reverse
        xs, acts, rews = [0], [], []
        while True:
            a = int(rng.integers(0, 4))
            x1, r, done = chain_step(xs[-1], a)
            xs.append(x1)
            acts.append(a)
            rews.append(r)
            if done or len(acts) == 25:
                break
        ep = Episode(np.array(xs, dtype=float)[:, None], acts, rews, done)
        reverse_replay(q, EncodedEpisode.build(ep, q), gamma, alpha)
        for t in reversed(range(len(acts))):
            tabular_update(Q, xs[t], acts[t], rews[t], xs[t + 1], done and t == len(acts) - 1, alpha, gamma)
    lin = np.stack([q.q_values(np.array([float(x)])) for x in range(N)])
    assert np.any(Q != q0)
    np.testing.assert_array_equal(lin, Q)


def test_one_reverse_replay_carries_terminal_reward_to_first_state():
    gamma = 0.9
    xs = np.arange(N, dtype=float)[:, None]
    ep = Episode(xs, np.zeros(N - 1, dtype=int), [-1.0] * (N - 2) + [999.0], True)
    q = onehot_q()
    reverse_replay(q, EncodedEpisode.build(ep, q), gamma, eta=1.0)
    # eta = 1 with one-hot features: one backward pass gives the exact returns of the episode
    want = [sum(gamma**k * r for k, r in enumerate(ep.rewards[t:])) for t in range(N - 1)]
    got = [q.q_values(np.array([float(x)]))[0] for x in range(N - 1)]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert got[0] > 500
    # the same pass in temporal order only reaches the last state
    q2 = onehot_q()
    q2.update(EncodedEpisode.build(ep, q2).enc, ep.actions, ep.rewards, True, gamma, 1.0, reverse=False)
    assert q2.q_values(np.array([0.0]))[0] == -1.0


def soccer_q(shared: bool = True) -> LinearQ:
    spec = grid_spec()
    return LinearQ(spec, FeatureSet.from_spec(spec, FeatureConfig()), ActionMap.soccer(True), shared=shared)


@pytest.mark.parametrize("shared", [True, False])
def test_symmetry_identities_hold_exactly(shared):
    q = soccer_q(shared)
    rng = np.random.default_rng(3)
    q.W[...] = rng.normal(size=q.W.shape)
    spec = q.spec
    states = rng.uniform(spec.low, spec.high, (300, spec.dim))
    states[:50, spec.mirror_half_index] = 0.0  # on the mirror plane itself
    states[:10, spec.mirror_sign < 0] = 0.0  # fixed points of the mirror: s == mirror(s)
    for s in states:
        qs, qm = q.q_values(s), q.q_values(spec.mirror(s))
        assert qs[3] == qm[2] and qs[2] == qm[3]  # Q(s, turn_left) == Q(mirror(s), turn_right)
        assert qs[0] == qm[0] and qs[1] == qm[1]  # forward/backward learned on one half only
    assert len({tuple(q.q_values(s)) for s in states[50:60]}) == 10  # and Q does depend on the state


def test_state_only_part_is_the_same_number_for_all_four_actions():
    """Paper §6: the state-only features "do not distinguish between the different possible next actions"."""
    q = soccer_q()
    rng = np.random.default_rng(11)
    spec = q.spec
    q.W[...] = rng.normal(size=q.W.shape)
    for _ in range(40):  # the updates of every action move the shared weights at the same canonical state
        s = rng.uniform(spec.low, spec.high, (2, spec.dim))
        q.update(q.encode(s), np.array([int(rng.integers(4))]), np.array([rng.normal(scale=5.0)]), False, 0.9, 0.2)
    q.W[:, 1:] = 0.0  # keep the shared column alone
    states = rng.uniform(spec.low, spec.high, (200, spec.dim))
    states[:20, spec.mirror_half_index] = 0.0
    values = np.stack([q.q_values(x) for x in states])
    assert np.all(values == values[:, :1])  # bit for bit, on both halves and on the mirror plane
    assert np.ptp(values[:, 0]) > 0.0  # and it is a function of the state


def test_every_action_updates_the_shared_weights_at_the_canonical_state():
    spec = grid_spec()
    rng = np.random.default_rng(12)
    s = rng.uniform(spec.low, spec.high, (2, spec.dim))
    s[0, spec.mirror_half_index] = -abs(s[0, spec.mirror_half_index])  # mirror(s) is the canonical one
    q = soccer_q()
    i, act = q.features.encode(spec.mirror(s[:1]))
    phi = np.zeros(q.features.size)
    np.add.at(phi, i[0], act[0])
    for a in range(4):
        q.W[:] = 0.0
        q.update(q.encode(s), np.array([a]), np.array([7.0]), True, 0.9, 0.2)
        w = q.W[:, 0]
        # the step went along phi(canonical state) for every action (its size depends on the head's input norm)
        np.testing.assert_allclose(w, (w @ phi) / (phi @ phi) * phi, rtol=1e-12, atol=1e-15)
        assert w @ phi > 0


def test_symmetric_updates_stay_symmetric():
    q = soccer_q()
    rng = np.random.default_rng(4)
    spec = q.spec
    for _ in range(50):
        s = rng.uniform(spec.low, spec.high, (2, spec.dim))
        q.update(q.encode(s), np.array([int(rng.integers(4))]), np.array([rng.normal()]), False, 0.9, 0.2)
    s = rng.uniform(spec.low, spec.high, (20, spec.dim))
    for x in s:
        qs, qm = q.q_values(x), q.q_values(spec.mirror(x))
        assert qs[3] == qm[2] and qs[0] == qm[0] and qs[1] == qm[1]


def test_updating_turn_left_trains_the_shared_turn_head_at_the_mirror_state():
    q = soccer_q()
    spec = q.spec
    s = np.random.default_rng(5).uniform(spec.low, spec.high, (2, spec.dim))
    s[0, spec.mirror_half_index] = abs(s[0, spec.mirror_half_index])  # s is canonical: the shared weights see s itself
    assert q.canonical_flags(s[:1])[0] == 0
    q.update(q.encode(s), np.array([3]), np.array([10.0]), True, 0.9, 0.2)
    assert q.q_values(s[0])[3] == pytest.approx(0.2 * 10.0, rel=1e-9)  # eta * delta, from zero weights
    assert q.q_values(spec.mirror(s[0]))[2] == q.q_values(s[0])[3]
    # The turn head (column 3) moved along phi(mirror(s)) alone, the features turn_left's head sees.
    i, a = q.features.encode(spec.mirror(s[:1]))
    phi_m = np.zeros(q.features.size)
    np.add.at(phi_m, i[0], a[0])
    turn = q.W[:, 3]
    assert turn @ phi_m > 0
    np.testing.assert_allclose(turn, (turn @ phi_m) / (phi_m @ phi_m) * phi_m, rtol=1e-12, atol=1e-15)


def dense_reference(q: LinearQ, states, actions, rewards, terminal, gamma, eta):
    """Independent numpy implementation of reversed replay with dense feature vectors (no symmetry)."""
    W = q.W.copy()  # noqa: N806
    phis = []
    for s in states:
        i, a = q.features.encode(s[None])
        phi = np.zeros(q.features.size)
        np.add.at(phi, i[0], a[0])
        phis.append(phi)
    off = 1 if q.shared else 0

    def qv(t, a):
        return phis[t] @ W[:, a + off] + (phis[t] @ W[:, 0] if q.shared else 0.0)

    for t in reversed(range(len(actions))):
        if terminal and t == len(actions) - 1:
            target = rewards[t]
        else:
            target = rewards[t] + gamma * max(qv(t + 1, b) for b in range(q.n_actions))
        delta = target - qv(t, actions[t])
        g = eta * delta / ((2.0 if q.shared else 1.0) * (phis[t] @ phis[t]))  # Q(s, a) moves by eta * delta
        W[:, actions[t] + off] += g * phis[t]
        if q.shared:
            W[:, 0] += g * phis[t]
    return W


def test_kernel_matches_dense_numpy_reference():
    spec = grid_spec()
    q = LinearQ(spec, FeatureSet.from_spec(spec), ActionMap.plain(4), shared=True)
    rng = np.random.default_rng(6)
    q.W[...] = rng.normal(scale=0.1, size=q.W.shape)
    states = rng.uniform(spec.low, spec.high, (13, spec.dim))
    actions, rewards = rng.integers(0, 4, 12), rng.normal(size=12)
    want = dense_reference(q, states, actions, rewards, True, 0.95, 0.5)
    q.update(q.encode(states), actions, rewards, True, 0.95, 0.5)
    np.testing.assert_allclose(q.W, want, rtol=1e-10, atol=1e-12)


def dense_soccer_reference(q: LinearQ, states, actions, rewards, terminal, gamma, eta):
    """Independent numpy reversed replay with the soccer symmetry: the head of a sees c(s, a), the shared weights
    the canonical state, with dense feature vectors and the normalised step."""
    W = q.W.copy()  # noqa: N806
    spec = q.spec

    def dense(x):
        i, a = q.features.encode(x[None])
        phi = np.zeros(q.features.size)
        np.add.at(phi, i[0], a[0])
        return phi

    canon = q.canonical_flags(states)
    phi = [(dense(s), dense(spec.mirror(s))) for s in states]
    heads = {0: 1, 1: 2, 2: 3, 3: 3}  # weight columns (0 is the shared one)

    def seen(t, a):
        return phi[t][canon[t]] if a in (0, 1) else phi[t][0] if a == 2 else phi[t][1]

    def qv(t, a):
        return seen(t, a) @ W[:, heads[a]] + phi[t][canon[t]] @ W[:, 0]

    for t in reversed(range(len(actions))):
        target = rewards[t] if terminal and t == len(actions) - 1 else rewards[t] + gamma * max(
            qv(t + 1, b) for b in range(4))
        a = int(actions[t])
        delta = target - qv(t, a)
        g = eta * delta / (seen(t, a) @ seen(t, a) + phi[t][canon[t]] @ phi[t][canon[t]])
        W[:, heads[a]] += g * seen(t, a)
        W[:, 0] += g * phi[t][canon[t]]
    return W


def test_soccer_kernel_matches_dense_numpy_reference():
    q = soccer_q()
    spec = q.spec
    rng = np.random.default_rng(13)
    q.W[...] = rng.normal(scale=0.1, size=q.W.shape)
    states = rng.uniform(spec.low, spec.high, (25, spec.dim))
    states[3, spec.mirror_half_index] = 0.0
    actions, rewards = rng.integers(0, 4, 24), rng.normal(size=24)
    want = dense_soccer_reference(q, states, actions, rewards, True, 0.95, 0.5)
    q.update(q.encode(states), actions, rewards, True, 0.95, 0.5)
    np.testing.assert_allclose(q.W, want, rtol=1e-10, atol=1e-12)
    assert set(q.canonical_flags(states)) == {0, 1}


def test_one_update_moves_q_by_exactly_eta_delta():
    spec = grid_spec()
    q = LinearQ(spec, FeatureSet.from_spec(spec), ActionMap.soccer(True))
    s = np.random.default_rng(7).uniform(spec.low, spec.high, (2, spec.dim))
    for a in range(4):  # turn_left's head sees mirror(s), the shared weights the canonical state
        q.W[:] = 0.0
        q.update(q.encode(s), np.array([a]), np.array([50.0]), True, 0.9, eta=0.2)
        assert q.q_values(s[0])[a] == pytest.approx(10.0, rel=1e-9)


def test_greedy_ties_go_to_lowest_index():
    q = soccer_q()
    assert q.greedy(np.zeros(q.spec.dim)) == 0
    q.W[:, 2] = 1.0  # walk_backward's head (column 2 = head 1 with the shared column 0)
    q.W[:, 3] = 1.0  # the turn head: turn_right and turn_left tie with walk_backward
    assert q.greedy(np.zeros(q.spec.dim)) == 1


def test_bad_sequences_raise():
    q = onehot_q()
    enc = q.encode(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="needs 2 states"):
        q.update(enc, np.array([0]), np.array([1.0]), True, 0.9, 0.1)
    with pytest.raises(ValueError, match="NaN or inf"):
        q.encode(np.array([[np.inf]]))
    with pytest.raises(ValueError, match="mirror"):
        LinearQ(q.spec, q.features, ActionMap.soccer(True))


def test_fast_reverse_replay_equals_transition_by_transition_updates():
    spec = grid_spec()
    rng = np.random.default_rng(8)
    states = rng.uniform(spec.low, spec.high, (21, spec.dim))
    states[5, spec.mirror_half_index] = 0.0
    actions, rewards = rng.integers(0, 4, 20), rng.normal(size=20)
    qa, qb = soccer_q(), soccer_q()
    qa.W[...] = qb.W[...] = rng.normal(size=qa.W.shape)
    enc = qa.encode(states)
    qa.update(enc, actions, rewards, True, 0.97, 0.3)  # one call: sums reused between transitions
    for t in reversed(range(20)):  # one transition per call: sums computed afresh
        qb.update(enc, actions, rewards, True, 0.97, 0.3, t_range=(t, t + 1))
    np.testing.assert_allclose(qa.W, qb.W, rtol=1e-9, atol=1e-9)
    assert not np.allclose(qa.W, soccer_q().W)


def test_cached_overlap_is_the_dot_product_of_state_and_mirror_features():
    q = soccer_q()
    spec = q.spec
    s = np.random.default_rng(9).uniform(spec.low, spec.high, (5, spec.dim))
    enc = q.encode(s)
    for t in range(5):
        d = [np.zeros(q.features.size), np.zeros(q.features.size)]
        for e in range(2):
            np.add.at(d[e], enc.idx[t, e], enc.act[t, e])
        assert enc.cross[t] == pytest.approx(d[0] @ d[1], abs=1e-12)
        assert enc.sqn[t, 0] == pytest.approx(d[0] @ d[0], abs=1e-12)


@pytest.mark.parametrize("shared", [True, False])
def test_soccer_q_values_match_dense_features_of_the_state_each_action_sees(shared):
    """Q(s, a) = phi(canon(s)) . theta_shared + phi(c(s, a)) . theta_head(a), c(s, a) being s, mirror(s) or the
    canonical one of the two; checks the kernel's per-encoding column selection (the mirrored encoding computes only
    the columns it serves)."""
    q = soccer_q(shared)
    rng = np.random.default_rng(8)
    q.W[...] = rng.normal(size=q.W.shape)
    spec = q.spec
    states = rng.uniform(spec.low, spec.high, (40, spec.dim))

    def dense(x):
        i, a = q.features.encode(x)
        out = np.zeros((x.shape[0], q.features.size))
        for r in range(x.shape[0]):
            np.add.at(out[r], i[r], a[r])
        return out

    phi, phi_m = dense(states), dense(spec.mirror(states))
    canon = q.canonical_flags(states)
    off = 1 if shared else 0
    for t, s in enumerate(states):
        half = phi_m[t] if canon[t] else phi[t]
        seen = {0: half, 1: half, 2: phi[t], 3: phi_m[t]}  # forward, backward: canonical; right: s; left: mirror(s)
        heads = {0: 0, 1: 1, 2: 2, 3: 2}
        # the shared state-only weights are read at the canonical state for every action
        want = [seen[a] @ q.W[:, heads[a] + off] + (half @ q.W[:, 0] if shared else 0.0) for a in range(4)]
        np.testing.assert_allclose(q.q_values(s), want, rtol=1e-12, atol=1e-9)
    assert canon.min() == 0 and canon.max() == 1  # both halves were exercised


def test_an_episode_has_one_state_more_than_actions():
    for n_states in (3, 5):
        with pytest.raises(ValueError, match="T\\+1 states"):
            Episode(np.zeros((n_states, 2)), [0, 1, 2], [0.0, 0.0, 0.0], True)
    assert len(Episode(np.zeros((4, 2)), [0, 1, 2], [0.0, 0.0, 0.0], True)) == 3


def test_episode_memory_keeps_the_newest_episodes_and_replays_them_oldest_first():
    q = soccer_q()
    rng = np.random.default_rng(14)
    q.W[...] = rng.normal(size=q.W.shape)
    items = []
    for k in range(5):
        states = rng.uniform(q.spec.low, q.spec.high, (4 + k, q.spec.dim))
        ep = Episode(states, rng.integers(0, 4, 3 + k), rng.normal(size=3 + k), k % 2 == 0)
        items.append(EncodedEpisode.build(ep, q))
    memory = EpisodeMemory(3)
    memory.extend(items)
    assert len(memory) == 3 and all(a is b for a, b in zip(memory, items[2:], strict=True))  # the oldest two dropped
    w0 = q.W.copy()
    assert memory.replay(q, 0.9, 0.3) == sum(len(it.episode) for it in items[2:])
    oldest_first, newest_first = soccer_q(), soccer_q()
    oldest_first.W[...] = newest_first.W[...] = w0
    for it in items[2:]:
        reverse_replay(oldest_first, it, 0.9, 0.3)
    for it in reversed(items[2:]):
        reverse_replay(newest_first, it, 0.9, 0.3)
    np.testing.assert_array_equal(q.W, oldest_first.W)
    assert not np.allclose(q.W, newest_first.W)  # the order changes the weights, so the check above tells them apart
    with pytest.raises(ValueError, match="capacity"):
        EpisodeMemory(0)
