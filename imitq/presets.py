"""Named learner presets: the configurations whose results the README reports, each with the command behind its row.

A preset is a set of AgentConfig overrides on top of the paper's setup; `--preset NAME` picks one (`paper`, the
default, changes nothing), and individual flags override it further.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from imitq.config import AgentConfig, setup_config, with_overrides


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    overrides: dict[str, Any] = field(default_factory=dict)
    command: str = ""  # the command that reproduces the preset's README row (python experiments/...)


PRESETS: dict[str, Preset] = {p.name: p for p in (
    Preset("paper", "the paper's algorithm (§2-7), eta 0.2 read as the step of Q itself: one update moves "
           "Q(s, a) by 0.2 * delta (normalised LMS; eq. 4 as printed would move it by 0.2 * |phi|^2 * delta)",
           {}, "python experiments/fig2.py && python experiments/fig3.py"),
)}
DEFAULT_PRESET = "paper"


def agent_config(setup: str, preset: str = DEFAULT_PRESET, overrides: dict[str, Any] | None = None) -> AgentConfig:
    """The AgentConfig of `setup` under `preset`, then the dotted-path `overrides` (e.g. {"gamma": 0.99})."""
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {preset!r}")
    return with_overrides(setup_config(setup), {**PRESETS[preset].overrides, **(overrides or {})})
