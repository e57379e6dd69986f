"""experiments/fig2.py: a grid without a setup that learns from the teacher records none."""

from __future__ import annotations

from tests.conftest import experiment_script


def test_a_grid_of_setup_i_records_no_teacher(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    out = tmp_path / "f2"
    fig2 = experiment_script("fig2")
    assert fig2.main(["--seeds", "1", "--trials", "1", "--setups", "i", "--jobs", "1", "--out", str(out)]) == 0
    assert not (out / "teacher").exists()  # 36 teacher episodes that no run would use
    assert "| i | 0.98 | 1 x 1 |" in capsys.readouterr().out
    assert (out / "report.md").is_file()
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["setup-i_gamma0.98_seed100"]  # the held-out seeds
    # A smaller grid into the same folder: its table is its own runs', not every run the folder holds (it had read
    # "2 x 1" beside a report of one seed).
    assert fig2.main(["--seeds", "2", "--trials", "1", "--setups", "i", "--jobs", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    assert fig2.main(["--seeds", "1", "--trials", "1", "--setups", "i", "--jobs", "1", "--out", str(out)]) == 0
    assert "| i | 0.98 | 1 x 1 |" in capsys.readouterr().out
