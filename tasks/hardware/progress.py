"""The real-robot protocol's progress line, and the battery clock that survives a crash or a battery swap.

The learner (imitq's `run_experiment`) alternates a training and a scoring episode per trial and checkpoints after
each trial, so a run resumes with nothing lost but the trial in progress. This is a callback for it (the learner's
callback protocol: `on_run_start`, `on_episode_end`, `on_run_end`) that prints, after each trial,

    trial 12/200: training success, scoring timeout; success rate 0.45 (last 20 scoring); battery 0:41:24

and keeps the robot time since the last battery swap in `battery.json` in the run folder (written atomically after
every episode, and at the end of a run stopped mid-episode), so the figure carries over a resume. `battery_swapped(run_dir)` (or
`python -m tasks.hardware battery --run DIR --swapped`) starts it again.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import sys
from pathlib import Path
from typing import Any, TextIO

from robosapien_io import atomic
from tasks.hardware.executor import MACRO_ACTION_S

BATTERY_FILE = "battery.json"


def _write_atomic(path: Path, data: dict[str, Any]) -> None:
    atomic.write_json(path, data, sort_keys=False)


def read_battery(run_dir: str | Path, *, strict: bool = False) -> dict[str, Any]:
    """{"robot_s": seconds of robot time since the last swap, "swapped": ISO time or ""}; zero for a new run.

    An unreadable clock file reads as zero (the learner's run goes on), or, with `strict` (the `battery` command,
    which only reports it), is a ValueError naming the file."""
    path = Path(run_dir) / BATTERY_FILE
    try:
        data = json.loads(path.read_text())
        robot_s = float(data["robot_s"])
        if not (math.isfinite(robot_s) and robot_s >= 0):
            raise ValueError(f"robot_s: expected seconds >= 0, got {data['robot_s']!r}")
        return {"robot_s": robot_s, "swapped": str(data.get("swapped", ""))}
    except FileNotFoundError:
        return {"robot_s": 0.0, "swapped": ""}
    except (OSError, ValueError, KeyError, TypeError) as e:
        if strict:
            raise ValueError(f"{path}: not a battery clock ({type(e).__name__}: {e}); `battery --run "
                             f"{run_dir} --swapped` starts it again") from None
        return {"robot_s": 0.0, "swapped": ""}  # an unreadable clock restarts rather than stopping the run


def battery_swapped(run_dir: str | Path) -> None:
    """Fresh batteries: the battery clock starts again."""
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    _write_atomic(Path(run_dir) / BATTERY_FILE, {"robot_s": 0.0, "swapped": _dt.datetime.now(_dt.UTC).isoformat(
        timespec="seconds")})


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class TrialProgress:
    """The learner callback printing one line per trial (see the module docstring)."""

    def __init__(self, output: TextIO | None = None) -> None:
        self.out = output if output is not None else sys.stderr
        self.run_dir: Path | None = None
        self.trials: int | None = None
        self.window: int | None = None
        self.robot_s = 0.0
        self._swapped = ""
        self._outcomes: dict[str, str] = {}
        self._episode_actions = 0  # the robot's actions in the episode under way (counted at its end)
        self.lines: list[str] = []

    def on_run_start(self, config: dict[str, Any], run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
        self.trials, self.window = config.get("trials"), config.get("window")
        battery = read_battery(self.run_dir)
        self.robot_s, self._swapped = battery["robot_s"], battery["swapped"]

    def on_step(self, env: Any, action: int, reward: float, info: Any) -> None:
        self._episode_actions += 1

    def _add_robot_time(self, n_actions: int) -> None:
        if self.run_dir is not None:
            battery = read_battery(self.run_dir)
            if battery["swapped"] != self._swapped:  # `battery --swapped` ran meanwhile (at a reset prompt, say)
                self.robot_s, self._swapped = battery["robot_s"], battery["swapped"]
        self.robot_s += n_actions * MACRO_ACTION_S
        if self.run_dir is not None:
            _write_atomic(self.run_dir / BATTERY_FILE, {"robot_s": self.robot_s, "swapped": self._swapped})

    def on_episode_end(self, trial: int, kind: str, episode: int, outcome: str, ret: float, n_actions: int,
                       duration_s: float, success_rate: float, *rest: Any) -> None:
        self._episode_actions = 0
        self._add_robot_time(n_actions)
        self._outcomes[kind] = outcome
        if kind != "scoring":
            return
        of = f"/{self.trials}" if self.trials else ""
        line = (f"trial {trial + 1}{of}: training {self._outcomes.get('training', '-')}, scoring {outcome}; "
                f"success rate {success_rate:.2f} (last {self.window} scoring); battery {_clock(self.robot_s)}")
        self.lines.append(line)
        self.out.write(line + "\n")
        self.out.flush()
        self._outcomes = {}

    def on_run_end(self) -> None:
        # A run stopped mid-episode (Ctrl-C, a lost link): the robot walked those actions on its batteries too, though
        # the resumed run plays the episode again.
        if self._episode_actions:
            self._add_robot_time(self._episode_actions)
            self._episode_actions = 0
