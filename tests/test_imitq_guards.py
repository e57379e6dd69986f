"""The imitq command line's guards: bad input is refused in one line before anything is lost, and recorded or
learned work is never thrown away by a check that could have run first."""

from __future__ import annotations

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
