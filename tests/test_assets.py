"""Data files are reached through importlib.resources as real paths (tasks/assets.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tasks import assets


def test_models_and_hardware_files_are_real_paths():
    assert isinstance(assets.models_dir(), Path)
    assert (assets.models_dir() / "scene.xml").is_file()
    conf = assets.hardware_path("lircd", "robosapien.lircd.conf")
    assert conf.is_file() and "begin remote" in conf.read_text()
    assert assets.hardware_path("firmware", "robosapien_ir_bridge", "robosapien_ir_bridge.ino").is_file()


def test_missing_data_file_names_package_and_file():
    with pytest.raises(FileNotFoundError, match=r"nope\.conf in package tasks\.hardware"):
        assets.hardware_path("lircd", "nope.conf")
    with pytest.raises(FileNotFoundError, match="model file not found"):
        assets.model_path("robosapien", "nope.xml")
