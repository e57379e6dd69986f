"""A teacher dataset recorded in a non-nominal world (`imitq teach --perception camera --variation realistic`)
recovers, through Minari, the env its episodes were played in."""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from imitq.cli import main  # noqa: E402


def test_recover_environment_makes_the_teachers_world(tmp_path, monkeypatch):
    import minari

    out = tmp_path / "teacher"
    assert main(["teach", "--out", str(out), "--episodes", "1", "--seed", "3", "--perception", "camera",
                 "--variation", "realistic"]) == 0
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out))
    ds = minari.load_dataset("robosapien/teacher-scripted-v0")
    for spec in (ds.spec.env_spec, ds.recover_environment(eval_env=True).spec):
        assert spec.kwargs["perception"] == "camera" and spec.kwargs["variation"]["friction"] > 0
    ep = next(ds.iterate_episodes())
    env = ds.recover_environment()
    obs, _ = env.reset(seed=int(ep.infos["reset_seed"][0]))
    np.testing.assert_array_equal(obs, ep.observations[0])
    # the first action's observation too: the camera's world model, not the ground truth, is what the teacher saw
    obs, *_ = env.step(int(ep.actions[0]))
    np.testing.assert_array_equal(obs, ep.observations[1])
