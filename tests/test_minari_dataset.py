"""Teacher datasets follow Minari's conventions: Minari's own CLI and loaders work on what `imitq teach` writes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from imitq.dataset import TeacherDataError, dataset_id, load_teacher_episodes, save_teacher_dataset
from imitq.experiment import SCORING_ID, TRAINING_ID
from imitq.replay import Episode

DS_ID = "robosapien/teacher-scripted-v0"


def _episodes(dim=27):
    rng = np.random.default_rng(4)
    return [Episode(rng.normal(size=(5, dim)), rng.integers(0, 4, 4), -np.ones(4), True, source="teacher",
                    outcome="success", meta={"kind": "scoring", "position": 3, "seed": 11}),
            Episode(rng.normal(size=(3, dim)), rng.integers(0, 4, 2), -np.ones(2), False, source="teacher",
                    outcome="timeout", meta={"kind": "training", "seed": 12})]


@pytest.fixture(scope="module")
def teacher_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("m") / "teacher"
    save_teacher_dataset(root, _episodes(), info={"teacher": "scripted", "seed": 0}, env_id=TRAINING_ID,
                         eval_env_id=SCORING_ID, description="two test episodes")
    return root


def _minari_cli(root: Path, *args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("minari")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "MINARI_DATASETS_PATH": str(root), "COLUMNS": "200"})


def test_dataset_id_is_namespaced():
    assert dataset_id("scripted") == DS_ID
    assert dataset_id("Keyboard teacher") == "robosapien/teacher-keyboard-teacher-v0"


def test_minari_list_local_and_show(teacher_root):
    listed = _minari_cli(teacher_root, "list", "local")
    assert listed.returncode == 0, listed.stderr[-2000:]
    assert DS_ID in listed.stdout
    shown = _minari_cli(teacher_root, "show", DS_ID)
    assert shown.returncode == 0, shown.stderr[-2000:]
    assert "RoboSapien/Training-v0" in shown.stdout and "RoboSapien/ScoringTest-v0" in shown.stdout
    assert "two test episodes" in shown.stdout


def test_load_dataset_recovers_both_environments(teacher_root, monkeypatch):
    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(teacher_root))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = minari.load_dataset(DS_ID)
    meta = ds.storage.metadata
    assert meta["author"] == {"robosapien-soccer"} and meta["description"] == "two test episodes"
    assert "robosapien-soccer" in meta["code_permalink"] and meta["algorithm_name"] == "scripted"
    env = ds.recover_environment()
    eval_env = ds.recover_environment(eval_env=True)
    assert env.spec.id == "RoboSapien/Training-v0" and eval_env.spec.id == "RoboSapien/ScoringTest-v0"
    obs, info = eval_env.reset(seed=0, options={"position": 3})
    assert obs.shape == (27,) and info["position"] == 3
    env.close()
    eval_env.close()
    first = next(ds.iterate_episodes())
    assert list(first.infos["outcome"]) == ["", "", "", "", "success"]
    assert first.infos["situation"][0] == "scoring" and first.infos["position"][0] == 3
    assert first.infos["reset_seed"][0] == 11


def test_round_trip_through_the_learner_loader(teacher_root):
    back = load_teacher_episodes(teacher_root, state_dim=27, n_actions=4)
    assert [e.outcome for e in back] == ["success", "timeout"]
    assert back[0].meta == {"kind": "scoring", "position": 3, "seed": 11}
    assert back[1].meta == {"kind": "training", "seed": 12}
    assert len(load_teacher_episodes(teacher_root / "robosapien" / "teacher-scripted-v0", successful_only=True)) == 1


def _write_previous_version(path: Path, episodes) -> None:
    """What the previous `imitq teach` wrote: DIR/data with the id `teacher-v0`, outcomes only in imitq_teacher.json."""
    import gymnasium
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer

    staging = path.parent / "staging"
    buffers = []
    for k, ep in enumerate(episodes):
        n = len(ep)
        term, trunc = np.zeros(n, bool), np.zeros(n, bool)
        term[-1], trunc[-1] = ep.terminal, not ep.terminal
        buffers.append(EpisodeBuffer(id=k, seed=ep.meta.get("seed"), observations=ep.states, actions=ep.actions,
                                     rewards=ep.rewards, terminations=term, truncations=trunc, infos={}))
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(staging)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            minari.create_dataset_from_buffers(
                "teacher-v0", buffers, observation_space=gymnasium.spaces.Box(-np.inf, np.inf, (27,), np.float64),
                action_space=gymnasium.spaces.Discrete(4), algorithm_name="scripted", author="imitq",
                description="old", data_format="arrow")
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old
    (staging / "teacher-v0").rename(path)
    meta = {"format": "imitq-teacher", "version": 1, "episodes": [{"outcome": e.outcome, "length": len(e), **e.meta}
                                                                   for e in episodes]}
    (path / "imitq_teacher.json").write_text(json.dumps(meta))


def test_a_dataset_of_the_previous_version_still_loads(tmp_path):
    eps = _episodes()
    _write_previous_version(tmp_path / "old", eps)
    back = load_teacher_episodes(tmp_path / "old", state_dim=27, n_actions=4)
    assert [e.outcome for e in back] == ["success", "timeout"]
    np.testing.assert_array_equal(back[0].states, eps[0].states)
    assert back[0].meta["position"] == 3


def test_a_teacher_info_file_of_the_wrong_shape_is_a_clear_error(tmp_path):
    root = tmp_path / "teacher"
    save_teacher_dataset(root, _episodes(), info={"teacher": "scripted"}, env_id=TRAINING_ID, eval_env_id=SCORING_ID)
    info = next(root.rglob("imitq_teacher.json"))
    info.write_text("[1, 2]")
    with pytest.raises(TeacherDataError, match=r"imitq_teacher.json: expected a JSON object"):
        load_teacher_episodes(root)


def test_several_datasets_under_one_root_need_a_choice(tmp_path):
    save_teacher_dataset(tmp_path / "a", _episodes(9), info={"teacher": "scripted"})
    other = tmp_path / "a" / "robosapien" / "teacher-other-v0"
    (tmp_path / "a" / "robosapien" / "teacher-scripted-v0").rename(other)
    save_teacher_dataset(tmp_path / "b", _episodes(9), info={"teacher": "scripted"})
    (tmp_path / "b" / "robosapien" / "teacher-scripted-v0").rename(tmp_path / "a" / "robosapien" / "teacher-scripted-v0")
    with pytest.raises(TeacherDataError, match="several datasets"):
        load_teacher_episodes(tmp_path / "a")
    assert len(load_teacher_episodes(other)) == 2


def test_has_teacher_dataset(teacher_root, tmp_path):
    from imitq.dataset import has_teacher_dataset

    assert has_teacher_dataset(teacher_root)
    assert not has_teacher_dataset(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    assert not has_teacher_dataset(tmp_path / "empty")


@pytest.mark.skipif(os.name != "posix", reason="POSIX permissions")
def test_writing_loses_nothing_and_honours_the_umask(tmp_path):
    precious = tmp_path / "notes.txt"
    precious.write_text("mine")
    other = tmp_path / "other"
    other.mkdir()
    (other / "a.txt").write_text("mine too")
    for path in (precious, other):
        with pytest.raises(TeacherDataError, match="not a teacher dataset: not replaced"):
            save_teacher_dataset(path, _episodes(), info={"teacher": "scripted"})
    assert precious.read_text() == "mine" and (other / "a.txt").read_text() == "mine too"
    old = os.umask(0o022)
    try:
        root = save_teacher_dataset(tmp_path / "ds", _episodes(), info={"teacher": "scripted"})
        save_teacher_dataset(root, _episodes()[:1], info={"teacher": "scripted"})  # a dataset is replaced
    finally:
        os.umask(old)
    assert len(load_teacher_episodes(root)) == 1
    folders = [root, *[p for p in root.rglob("*") if p.is_dir()]]
    assert {oct(p.stat().st_mode & 0o777) for p in folders} == {oct(0o755)}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "notes.txt", "other"]  # no staging or .old left


def test_a_dataset_a_killed_teach_set_aside_is_named_where_it_is_missing(tmp_path):
    """replacing_dir renames the old dataset aside, then the new one in: killed between the two, only the old one is
    left, under a hidden name; the message says where it is."""
    save_teacher_dataset(tmp_path / "teacher", _episodes(), info={"teacher": "scripted"})
    aside = tmp_path / ".teacher.0123456789ab.old"
    (tmp_path / "teacher").rename(aside)
    with pytest.raises(TeacherDataError, match=rf"not found: .*teacher \({aside} is the dataset a killed teach set "
                                               r"aside: rename it to teacher\)"):
        load_teacher_episodes(tmp_path / "teacher")
    aside.rename(tmp_path / "teacher")
    assert len(load_teacher_episodes(tmp_path / "teacher")) == len(_episodes())
