"""Policy files and teacher datasets: round trips and clear errors for bad files."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import imitq
from imitq.agent import build_q, setup_config
from imitq.dataset import TeacherDataError, load_teacher_episodes, save_teacher_dataset
from imitq.policy import PolicyFileError, load_policy, save_policy
from imitq.replay import Episode

sys.path.insert(0, str(Path(__file__).parent))
from test_imitq_toys import grid_spec  # noqa: E402

SPEC = grid_spec()


@pytest.fixture
def saved(tmp_path):
    q = build_q(SPEC, setup_config("iv"))
    q.W[...] = np.random.default_rng(0).normal(size=q.W.shape)
    save_policy(tmp_path / "policy", q, 0.98, info={"note": "test"})
    return tmp_path, q


def test_policy_round_trip(saved):
    d, q = saved
    states = np.random.default_rng(1).uniform(SPEC.low, SPEC.high, (50, SPEC.dim))
    for path in (d, d / "policy.json", d / "policy.npz", d / "policy"):
        pol = imitq.load_policy(path)
        assert pol.gamma == 0.98
        assert [pol.act(s) for s in states] == [q.greedy(s) for s in states]
    assert len({load_policy(d).act(s) for s in states}) > 1
    with pytest.raises(ValueError, match="expects a state of 9"):
        load_policy(d).act(np.zeros(27))


def test_policy_file_is_pickle_free(saved):
    d, q = saved
    with np.load(d / "policy.npz", allow_pickle=False) as z:
        assert z.files == ["W"] and z["W"].dtype == np.float64
    meta = json.loads((d / "policy.json").read_text())
    assert meta["format"] == "imitq-policy" and meta["version"] == 1
    # the checksum is the SHA-256 of the weights' C-ordered little-endian bytes, which any reader can recompute
    assert meta["arrays"]["W"]["sha256"] == hashlib.sha256(np.ascontiguousarray(q.W, "<f8").tobytes()).hexdigest()


def _edit_json(d: Path, fn):
    meta = json.loads((d / "policy.json").read_text())
    fn(meta)
    (d / "policy.json").write_text(json.dumps(meta))


@pytest.mark.parametrize("damage,match", [
    (lambda d: (d / "policy.npz").write_bytes((d / "policy.npz").read_bytes()[:500]), "cannot read weights"),
    (lambda d: (d / "policy.npz").unlink(), "is missing"),
    (lambda d: (d / "policy.json").write_text("{not json"), "not valid JSON"),
    (lambda d: _edit_json(d, lambda m: m.update(version=99)), "unsupported policy version 99"),
    (lambda d: _edit_json(d, lambda m: m.update(version=0)), "unsupported policy version 0"),
    (lambda d: _edit_json(d, lambda m: m.update(format="other")), "not an imitq policy"),
    (lambda d: _edit_json(d, lambda m: m["arrays"]["W"].update(sha256="0" * 64)), "checksum mismatch"),
    (lambda d: _edit_json(d, lambda m: m["arrays"]["W"].update(shape=[3, 4])), "has shape"),
    (lambda d: _edit_json(d, lambda m: m["arrays"]["W"].update(dtype="float32")), "float64, policy.json says"),
    (lambda d: _edit_json(d, lambda m: m.pop("state_spec")), "missing field"),
    (lambda d: _edit_json(d, lambda m: m["features"]["groups"].pop()), "feature configuration needs"),
])
def test_bad_policy_files_name_file_and_problem(saved, damage, match):
    d, _ = saved
    damage(d)
    with pytest.raises(PolicyFileError, match=match) as exc:
        load_policy(d)
    assert "policy." in str(exc.value)


def _save_weights(d: Path, W: np.ndarray) -> None:  # noqa: N803
    """Weights written in place with a matching checksum: only their values are wrong."""
    np.savez(d / "policy.npz", W=W)
    _edit_json(d, lambda m: m["arrays"]["W"].update(sha256=hashlib.sha256(np.ascontiguousarray(W, "<f8").tobytes())
                                                    .hexdigest()))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_weights_are_refused_even_with_a_matching_checksum(saved, bad):
    d, q = saved
    _save_weights(d, np.full(q.W.shape, bad))
    with pytest.raises(PolicyFileError, match=rf"policy\.npz: array W holds {q.W.size} non-finite value\(s\) "
                                              rf"\(NaN or inf\) of {q.W.size}; a policy's weights must be finite"):
        load_policy(d)
    W = q.W.copy()  # noqa: N806
    W[3, 1] = bad  # one is enough
    _save_weights(d, W)
    with pytest.raises(PolicyFileError, match=r"holds 1 non-finite value"):
        load_policy(d)


@pytest.mark.parametrize("value", ["no", "yes", 0, 1, None])
def test_shared_must_be_a_json_bool(saved, value):
    d, _ = saved
    _edit_json(d, lambda m: m.update(shared=value))
    with pytest.raises(PolicyFileError, match=rf"policy\.json: field 'shared' must be true or false, got {value!r}"):
        load_policy(d)


@pytest.mark.parametrize("value", ["run1/policy.npz", "../run1/policy.npz", "/tmp/policy.npz", "..\\policy.npz",
                                   "..", "", 3, None])
def test_npz_must_be_a_bare_file_name_beside_the_json(saved, value):
    d, q = saved
    other = d / "run1"  # another run's weights, of the same shape: 'npz' as a path would read them
    other.mkdir()
    save_policy(other / "policy", q, 0.98)
    _edit_json(d, lambda m: m.update(npz=value))
    with pytest.raises(PolicyFileError, match=r"policy\.json: field 'npz' must be the weights file's bare name, "
                                              r"beside policy\.json \(e\.g\. 'policy\.npz'\), got "):
        load_policy(d)


def test_a_policy_keeps_its_discount_action_map_and_shared_features(tmp_path):
    # a learner unlike the default one: no symmetry (four heads), no shared state-only features, gamma 0.9
    q = build_q(SPEC, setup_config("i", symmetry=False, shared_state_features=False))
    q.W[...] = np.random.default_rng(3).normal(size=q.W.shape)
    pol = load_policy(save_policy(tmp_path / "p", q, 0.9))
    assert pol.gamma == 0.9 and pol.q.action_map == q.action_map and not pol.q.shared
    for s in np.random.default_rng(4).uniform(SPEC.low, SPEC.high, (20, SPEC.dim)):
        np.testing.assert_array_equal(pol.q_values(s), q.q_values(s))


def test_policy_names_with_dots_keep_their_own_files(tmp_path):
    """A sweep names its policies by their settings ("eta0.1", "eta0.2"): each keeps its own pair of files, and loads
    back by the name it was saved under, with or without the .json."""
    qs = {}
    for name, seed in (("eta0.1", 6), ("eta0.2", 7), ("policy.v1.json", 8)):
        q = build_q(SPEC, setup_config("iv"))
        q.W[...] = np.random.default_rng(seed).normal(size=q.W.shape)
        qs[name] = q
        save_policy(tmp_path / name, q, 0.98)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "eta0.1.json", "eta0.1.npz", "eta0.2.json", "eta0.2.npz", "policy.v1.json", "policy.v1.npz"]
    s = np.random.default_rng(9).uniform(SPEC.low, SPEC.high, SPEC.dim)
    for name, q in qs.items():
        for path in {tmp_path / name, tmp_path / name.removesuffix(".json")}:
            np.testing.assert_array_equal(load_policy(path).q_values(s), q.q_values(s))


def test_a_loaded_policy_breaks_ties_to_the_lowest_action(tmp_path):
    q = build_q(SPEC, setup_config("iv"))  # zero weights: all four actions tie everywhere
    pol = load_policy(save_policy(tmp_path / "p", q, 0.98))
    assert {pol.act(s) for s in np.random.default_rng(5).uniform(SPEC.low, SPEC.high, (20, SPEC.dim))} == {0}
    q.W[:, 2:] = 1.0  # walk_backward's head and the turn head: actions 1, 2 and 3 tie above walk_forward
    pol = load_policy(save_policy(tmp_path / "p", q, 0.98))
    assert pol.act(np.zeros(SPEC.dim)) == 1


def test_missing_policy(tmp_path):
    with pytest.raises(PolicyFileError, match="not found"):
        load_policy(tmp_path / "nope.json")
    # A file that is there but is no policy is named as such, not as a missing "<name>.json".
    (tmp_path / "notes.md").write_text("# not a policy")
    with pytest.raises(PolicyFileError, match=r"notes\.md: not an imitq policy"):
        load_policy(tmp_path / "notes.md")
    # A stem with a dot in it (`save_policy(".../run.v2")` writes run.v2.json) still resolves to its json.
    save_policy(tmp_path / "run.v2", build_q(SPEC, setup_config("iv")), 0.98)
    assert load_policy(tmp_path / "run.v2").gamma == 0.98


def _episodes(n=3, dim=9):
    rng = np.random.default_rng(2)
    out = []
    for k in range(n):
        t = 4 + k
        out.append(Episode(rng.normal(size=(t + 1, dim)), rng.integers(0, 4, t), -np.ones(t), k != 1,
                           source="teacher", outcome="success" if k != 1 else "timeout", meta={"seed": k}))
    return out


def test_teacher_dataset_round_trip(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))  # nothing may land in the home folder
    eps = _episodes()
    path = save_teacher_dataset(tmp_path / "teacher", eps, info={"teacher": "test"})
    data = path / "robosapien" / "teacher-test-v0" / "data"
    assert (data / "metadata.json").is_file() and not (tmp_path / "home").exists()
    back = load_teacher_episodes(path, state_dim=9, n_actions=4)
    assert len(back) == 3
    for a, b in zip(eps, back, strict=True):
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.rewards, b.rewards)
        assert a.terminal == b.terminal and b.source == "teacher" and a.outcome == b.outcome
    assert len(load_teacher_episodes(data, successful_only=True)) == 2
    save_teacher_dataset(path, eps[:1])  # overwriting replaces the dataset
    assert len(load_teacher_episodes(path)) == 1


def test_bad_teacher_datasets(tmp_path):
    with pytest.raises(TeacherDataError, match="not found"):
        load_teacher_episodes(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(TeacherDataError, match="not a Minari dataset"):
        load_teacher_episodes(tmp_path / "empty")
    path = save_teacher_dataset(tmp_path / "t", _episodes())
    with pytest.raises(TeacherDataError, match=r"observations have shape \(9,\).*\(27,\)"):
        load_teacher_episodes(path, state_dim=27)
    with pytest.raises(TeacherDataError, match="action space"):
        load_teacher_episodes(path, n_actions=3)
    data = path / "robosapien" / "teacher-teacher-v0" / "data"
    for f in data.rglob("*.arrow"):
        f.write_bytes(b"garbage")
    with pytest.raises(TeacherDataError, match="cannot read"):
        load_teacher_episodes(path)
    (data / "metadata.json").write_text("{broken")
    with pytest.raises(TeacherDataError, match="cannot read"):
        load_teacher_episodes(path)


def test_a_file_of_a_finished_run_folder_is_named_as_no_policy_not_as_an_unfinished_run(saved):
    run, _ = saved
    (run / "checkpoint.json").write_text("{}")  # a finished run keeps its last checkpoint beside its policy
    (run / "metrics.csv").write_text("trial\n")
    with pytest.raises(PolicyFileError) as info:
        load_policy(run / "metrics.csv")
    assert str(info.value) == (f"{run / 'metrics.csv'}: not an imitq policy file; give the run folder {run} or its "
                               f"{run / 'policy.npz'}")
    # the folder itself, or its npz, is the policy
    assert load_policy(run).gamma == load_policy(run / "policy.npz").gamma == 0.98


@pytest.mark.parametrize("value, says", [(3.0, r"gamma must be a number in \(0, 1\], got 3.0"),
                                         (0, r"gamma must be a number in \(0, 1\], got 0"),
                                         ("0.98", "field 'gamma' must be a number, got '0.98'"),
                                         (True, "field 'gamma' must be a number, got True")])
def test_a_policy_s_gamma_is_checked_by_name(saved, value, says):
    d, _ = saved
    _edit_json(d, lambda m: m.update(gamma=value))
    with pytest.raises(PolicyFileError, match=rf"policy\.json: .*{says}"):
        load_policy(d)
