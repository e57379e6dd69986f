"""The experiment and diagnosis scripts' command lines: a flag is taken only spelt out in full, and every pointer
into imitq/README.md names a heading it has."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

from tests.conftest import experiment_script

ROOT = Path(__file__).resolve().parents[1]


def _diag(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(("script", "argv", "prefix"), [
    (lambda: experiment_script("fig2"), ["--seed", "1"], "--seed"),  # not --seeds
    (lambda: experiment_script("sweep"), ["--teacher", "t", "--out", "o"], "--teacher"),  # not --teacher-data
    (lambda: _diag("diag_teacher_replay"), ["--teacher", "t"], "--teacher"),
    (lambda: _diag("diag_greedy_loops"), ["--pol", "p"], "--pol"),  # not --policy
])
def test_a_prefix_of_a_flag_is_refused(tmp_path, monkeypatch, capsys, script, argv, prefix):
    monkeypatch.chdir(tmp_path)  # nothing written where the tests run, should a script get past its parser
    with pytest.raises(SystemExit) as exc:
        script().main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert f"unrecognized arguments: {prefix}" in err[-1] or f"required: {prefix}" in err[-1], err
    assert not any(tmp_path.iterdir())


def _headings(markdown: str) -> set[str]:
    """A README's section titles: its `#` headings and the bold words that open a paragraph."""
    found = {m.group(1).strip() for m in re.finditer(r"^#+\s+(.+)$", markdown, re.M)}
    return found | {m.group(1).strip() for m in re.finditer(r"^\*\*(.+?)\*\*", markdown, re.M)}


def test_every_pointer_into_the_learners_readme_names_one_of_its_headings():
    headings = _headings((ROOT / "imitq" / "README.md").read_text())
    pointers = []
    for path in [*(ROOT / "benchmarks").glob("*.py"), *(ROOT / "experiments").glob("*.py")]:
        text = " ".join(path.read_text().split())  # a pointer may wrap over two lines
        pointers += [(path.name, m.group(1)) for m in re.finditer(r'imitq/README\.md, "([^"]+)"', text)]
    assert pointers  # else the check below checks nothing
    missing = [(name, title) for name, title in pointers
               if not any(h == title or h.startswith(f"{title} (") for h in headings)]
    assert missing == [], sorted(headings)
