"""ExperimentConfig's counts: whole numbers in their ranges, or one message naming the field."""

from __future__ import annotations

import json

import numpy as np
import pytest

from imitq.agent import setup_config
from imitq.experiment import ExperimentConfig
from robosapien_io.args import SEED_MAX


@pytest.mark.parametrize("field, value, match", [
    ("seed", 1.5, r"seed must be a whole number in \[0, 4294967295\], got 1\.5 \(float\)"),
    ("seed", "3", r"seed must be a whole number in \[0, 4294967295\], got '3' \(str\)"),
    ("seed", True, r"seed must be a whole number in \[0, 4294967295\], got True \(bool\)"),
    ("seed", -1, r"seed must be in \[0, 4294967295\], got -1"),
    ("seed", SEED_MAX + 1, r"seed must be in \[0, 4294967295\], got 4294967296"),
    ("trials", 2.5, r"trials must be a whole number >= 0, got 2\.5 \(float\)"),
    ("trials", -1, r"trials must be >= 0, got -1"),
    ("scoring_positions", -1, r"scoring_positions must be >= 0, got -1"),
    ("scoring_positions", 1.0, r"scoring_positions must be a whole number >= 0, got 1\.0 \(float\)"),
    ("window", 0, r"window must be >= 1, got 0"),
    ("duration_window", False, r"duration_window must be a whole number >= 1, got False \(bool\)"),
    ("max_steps", 0, r"max_steps must be >= 1, got 0"),
])
def test_a_bad_count_is_refused_naming_its_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        ExperimentConfig(agent=setup_config("i"), **{field: value})


def test_the_bounds_and_numpy_integers_are_taken_as_plain_ints():
    cfg = ExperimentConfig(agent=setup_config("i"), seed=np.uint32(SEED_MAX), trials=np.int64(0), scoring_positions=0)
    assert type(cfg.seed) is int and cfg.seed == SEED_MAX and type(cfg.trials) is int
    assert json.loads(json.dumps(cfg.to_json()))["seed"] == SEED_MAX
