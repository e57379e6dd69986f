"""Generic triangular features (paper §4, eq. 5-6, Fig. 1)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from imitq.features import (
    DEFAULT_RESOLUTION_2D,
    DEFAULT_RESOLUTION_3D,
    FeatureConfig,
    FeatureSet,
    StateSpec,
    activation_1d,
)


def dense(fs: FeatureSet, states: np.ndarray) -> np.ndarray:
    idx, act = fs.encode(states)
    out = np.zeros((idx.shape[0], fs.size))
    for b in range(idx.shape[0]):
        np.add.at(out[b], idx[b], act[b])
    return out


def test_fig1_resolution_4_matches_eq5():
    # Fig. 1: e = 4 on [0, 1]: borders 0, .25, .5, .75, 1; feature j peaks on a_j, receptive field [a_{j-1}, a_{j+1}]
    fs = FeatureSet(np.array([0.0]), np.array([1.0]), [((0,), 4)])
    assert fs.size == 5
    xs = np.array([0.0, 0.1, 0.25, 0.3, 0.5, 0.61, 0.875, 1.0])
    got = dense(fs, xs[:, None])
    w = 0.25
    for b, x in enumerate(xs):
        want = [activation_1d(x, (j - 1) * w, (j + 1) * w) for j in range(5)]
        np.testing.assert_allclose(got[b], want, atol=1e-12)
    # a hand-computed point: x = 0.3 -> 0.8 on the feature at 0.25 and 0.2 on the one at 0.5
    np.testing.assert_allclose(got[3], [0, 0.8, 0.2, 0, 0], atol=1e-12)


def test_eq6_product_in_two_dimensions():
    fs = FeatureSet(np.array([0.0, -1.0]), np.array([6.0, 1.0]), [((0, 1), 3)])  # intervals of 2 and 2/3
    x = np.array([[2.5, 0.1]])
    got = dense(fs, x)[0].reshape(4, 4)  # index = i0 + 4 * i1 -> [i1, i0]
    for i0, i1 in itertools.product(range(4), range(4)):
        a0 = activation_1d(2.5, 2.0 * (i0 - 1), 2.0 * (i0 + 1))
        a1 = activation_1d(0.1, -1.0 + 2 / 3 * (i1 - 1), -1.0 + 2 / 3 * (i1 + 1))
        assert got[i1, i0] == pytest.approx(a0 * a1, abs=1e-12)


@pytest.mark.parametrize("n,e", [(1, 4), (2, 6), (3, 4), (4, 2)])
def test_exactly_2n_active_features_summing_to_one(n, e):
    rng = np.random.default_rng(n)
    low, high = -rng.uniform(1, 3, n), rng.uniform(1, 3, n)
    fs = FeatureSet(low, high, [(tuple(range(n)), e)])
    x = rng.uniform(low, high, (500, n))
    idx, act = fs.encode(x)
    assert idx.shape == act.shape == (500, 2**n)
    np.testing.assert_allclose(act.sum(1), 1.0, atol=1e-12)
    assert all(len(set(r)) == 2**n for r in idx.tolist())
    assert idx.min() >= 0 and idx.max() < (e + 1) ** n
    assert np.all(act > 0)  # random interior points: all 2^n corners strictly active


def test_outside_range_is_clipped():
    fs = FeatureSet(np.array([0.0, 0.0]), np.array([1.0, 1.0]), [((0, 1), 4)])
    a = dense(fs, np.array([[-5.0, 0.3], [7.0, 2.0]]))
    b = dense(fs, np.array([[0.0, 0.3], [1.0, 1.0]]))
    np.testing.assert_array_equal(a, b)


def test_grid_points_are_one_hot_and_exact():
    fs = FeatureSet(np.array([0.0]), np.array([5.0]), [((0,), 5)])
    d = dense(fs, np.arange(6.0)[:, None])
    np.testing.assert_array_equal(d, np.eye(6))


def test_nan_and_bad_shapes_raise():
    fs = FeatureSet(np.array([0.0]), np.array([1.0]), [((0,), 4)])
    with pytest.raises(ValueError, match="NaN"):
        fs.encode(np.array([[np.nan]]))
    with pytest.raises(ValueError, match="shape"):
        fs.encode(np.zeros((3, 2)))


def soccer_like_spec() -> StateSpec:
    rng = np.random.default_rng(0)
    reps = {f"r{k}": tuple(int(i) for i in rng.choice(27, 5, replace=False)) for k in range(7)}
    return StateSpec(tuple(f"v{i}" for i in range(27)), -np.ones(27), np.ones(27), reps)


def test_paper_feature_set_has_140_generic_features():
    fs = FeatureSet.from_spec(soccer_like_spec(), FeatureConfig())
    assert fs.n_generic == 140
    assert fs.n_active == 70 * 4 + 70 * 8
    assert fs.size == 70 * (DEFAULT_RESOLUTION_2D + 1) ** 2 + 70 * (DEFAULT_RESOLUTION_3D + 1) ** 3
    idx, act = fs.encode(np.random.default_rng(1).uniform(-1, 1, (10, 27)))
    np.testing.assert_allclose(act.sum(1), 140.0, atol=1e-9)


def test_a_states_squared_activations_lie_between_the_bounds_the_readme_derives():
    # imitq/README.md (the update): per set, 70 generic features on two variables and 70 on three, each contributing
    # between 2^-n and 1 to |phi|^2, so 26.25 <= |phi|^2 <= 140; eq. 4 as printed would scale each step by it.
    fs = FeatureSet.from_spec(soccer_like_spec(), FeatureConfig())
    rng = np.random.default_rng(2)
    _, act = fs.encode(rng.uniform(-1, 1, (5000, 27)))
    sq = (act**2).sum(1)
    assert sq.min() >= 70 / 4 + 70 / 8 - 1e-9 and sq.max() <= 140 + 1e-9


def test_state_spec_validation():
    for low, high in ((1.0, 0.0), (1.0, 1.0)):  # an empty range has no intervals to split
        with pytest.raises(ValueError, match="low < high"):
            StateSpec(("a",), np.array([low]), np.array([high]), {"r": (0,)})
    with pytest.raises(ValueError, match="bad indices"):
        StateSpec(("a",), np.array([0.0]), np.array([1.0]), {"r": (0, 3)})
    with pytest.raises(ValueError, match="change sign"):
        StateSpec(("a", "b"), np.zeros(2), np.ones(2), {"r": (0, 1)}, np.array([0, 1]), np.array([1.0, -1.0]), 0)
    spec = StateSpec(("a", "b"), np.zeros(2), np.ones(2), {"r": (0, 1)}, np.array([1, 0]), np.array([-1.0, -1.0]), 0)
    assert StateSpec.from_json(spec.to_json()).to_json() == spec.to_json()


def test_every_subset_of_the_configured_sizes_gets_a_generic_feature():
    spec = StateSpec(("a", "b", "c"), np.zeros(3), np.ones(3), {"ab": (0, 1), "abc": (0, 1, 2)})
    fs = FeatureSet.from_spec(spec, FeatureConfig(subset_sizes=(1, 2)))
    # sizes 1 and 2 of {a, b} (a subset as large as its representation included), then of {a, b, c}
    assert [dims for dims, _ in fs.groups] == [(0,), (1,), (0, 1), (0,), (1,), (2,), (0, 1), (0, 2), (1, 2)]
    with pytest.raises(ValueError, match="exceeds representation size 2"):
        FeatureSet.from_spec(spec, FeatureConfig(subset_sizes=(3,)))
    with pytest.raises(ValueError, match=r"subset_sizes must be one or more different whole numbers in \[1, 3\], got \(2, 4\)"):
        FeatureConfig(subset_sizes=(2, 4))


@pytest.mark.parametrize("value", [8.5, 8.0, True])
def test_a_whole_number_field_takes_whole_numbers_only(value):
    # The config mechanism's rule for every field whose default is a whole number (1.5 would run as 1).
    with pytest.raises(ValueError, match=rf"^resolution_2d must be a whole number, got {value!r} \("):
        FeatureConfig(resolution_2d=value)
    assert FeatureConfig(resolution_2d=np.int64(8)).resolution_2d == 8


def test_numpy_numbers_are_held_to_the_same_bounds_and_kept_as_plain_numbers():
    """A numpy scalar passed the whole-number rule but skipped the range check: a (10**6 + 1)**3 weight table."""
    import json

    from imitq.config import AgentConfig

    with pytest.raises(ValueError, match=r"resolution_3d must be a whole number in \[1, 30\], got np.int64\(1000000\)"):
        FeatureConfig(resolution_3d=np.int64(10**6))
    with pytest.raises(ValueError, match=r"eta must be a number in \(0, 1\]"):
        AgentConfig(eta=np.int64(-3))
    with pytest.raises(ValueError, match=r"gamma must be a number, got '0.9' \(str\)"):
        AgentConfig(gamma="0.9")
    cfg = AgentConfig(eta=np.float32(0.5), features=FeatureConfig(resolution_2d=np.int64(8)))
    assert type(cfg.eta) is float and type(cfg.features.resolution_2d) is int
    json.dumps(cfg.to_json())  # config.json holds it
