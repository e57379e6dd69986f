"""What the robot environment observes: a `Measurement` per step from a pluggable `PerceptionSource`.

A source supplies whatever it can measure, each piece optional:
- `robot_pose`: (x, y, heading) in the field frame (m, m, rad; heading counter-clockwise from +x), e.g. from an
  overhead tracker or the operator;
- `ball_xy`: the ball in the field frame;
- `ball_ego`, `left_post_ego`, `right_post_ego`: egocentric (x ahead, y left, m), e.g. from the head camera. Both posts
  fix the robot's pose (the posts' field positions are known), so a camera alone is enough;
- `own_left_post_ego`, `own_right_post_ego`: the own (blue) goal's posts, egocentric, left and right as an attacker
  facing that goal sees them; both fix the pose as well;
- `line_points_ego`: egocentric ground points (x ahead, y left, m) of the white field markings a head camera sees
  (tasks/perception/lines.py), the world model's line and centre-circle fixes;
- `fallen` and `outcome` where the source can tell (None = it cannot).

Sources here: `OperatorConsole` (prompts on a terminal; the test and fallback source) and `EmulatorPerception` (the
hardware-in-the-loop emulator's PERCEIVE request). The camera pipeline plugs in by implementing the same protocol.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
from dataclasses import asdict, dataclass, fields
from typing import Any, Protocol, TextIO, runtime_checkable

from tasks.actions import ACTION_DURATION
from tasks.hardware.errors import OperatorQuit, PerceptionError

# The robot environment's outcome names are the simulation's (tasks/soccer.py), plus "none" for "nothing happened".
EVENTS = ("success", "failure", "fall")
_OUTCOMES = (None, "none", *EVENTS)


def _vector(name: str, value: Any, n: int) -> tuple[float, ...] | None:
    if value is None:
        return None
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"Measurement.{name}: expected {n} numbers, got {value!r}") from None
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise ValueError(f"Measurement.{name}: expected {n} finite numbers, got {value!r}")
    return out


def _points(name: str, value: Any) -> tuple[tuple[float, float], ...] | None:
    if value is None:
        return None
    try:
        pts = tuple(_vector(name, p, 2) for p in value)
    except TypeError:
        raise ValueError(f"Measurement.{name}: expected a list of [x, y] points, got {value!r}") from None
    except ValueError as e:
        raise ValueError(f"{e} (in a list of [x, y] points)") from None
    return pts


@dataclass(frozen=True)
class Measurement:
    """One step's measurements; every field is optional (None = not measured / not seen)."""

    robot_pose: tuple[float, float, float] | None = None
    ball_xy: tuple[float, float] | None = None
    ball_ego: tuple[float, float] | None = None
    left_post_ego: tuple[float, float] | None = None
    right_post_ego: tuple[float, float] | None = None
    own_left_post_ego: tuple[float, float] | None = None  # the own (blue) goal's posts
    own_right_post_ego: tuple[float, float] | None = None
    line_points_ego: tuple[tuple[float, float], ...] | None = None  # the field markings' ground points; () = none seen
    fallen: bool | None = None
    outcome: str | None = None
    time_s: float | None = None  # the source's own time stamp (the emulator's simulated time)

    def __post_init__(self) -> None:
        for name, n in (("robot_pose", 3), ("ball_xy", 2), ("ball_ego", 2), ("left_post_ego", 2),
                        ("right_post_ego", 2), ("own_left_post_ego", 2), ("own_right_post_ego", 2)):
            object.__setattr__(self, name, _vector(name, getattr(self, name), n))
        object.__setattr__(self, "line_points_ego", _points("line_points_ego", self.line_points_ego))
        if self.fallen is not None and not isinstance(self.fallen, bool):
            raise ValueError(f"Measurement.fallen: expected true, false or null, got {self.fallen!r}")
        if self.outcome not in _OUTCOMES:
            raise ValueError(f"Measurement.outcome: expected one of {list(_OUTCOMES)}, got {self.outcome!r}")
        if self.time_s is not None and not math.isfinite(float(self.time_s)):
            raise ValueError(f"Measurement.time_s: expected a finite number, got {self.time_s!r}")

    def to_json(self) -> str:
        return json.dumps(asdict(self), separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str) -> Measurement:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"measurement: not JSON ({e}): {text[:80]!r}") from None
        if not isinstance(data, dict):
            raise ValueError(f"measurement: expected a JSON object, got {text[:80]!r}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"measurement: unknown field(s) {unknown}; expected some of {sorted(known)}")
        return cls(**data)


@runtime_checkable
class PerceptionSource(Protocol):
    """Supplies a Measurement after each action (the robot stands still then: STOP has been sent)."""

    def reset(self, task: str, episode: int) -> None:
        """Set up situation `episode` (0, 1, ... per environment; the scoring test's position is episode mod 10) of
        `task`: place robot and ball, or have them placed."""

    def measure(self) -> Measurement:
        """Measure the world now."""

    def close(self) -> None:
        """Release cameras, links, terminals."""


# -- operator console -------------------------------------------------------------------------------------------------
_EVENT_KEYS = {"": "none", "n": "none", "none": "none", "g": "success", "goal": "success", "success": "success",
               "o": "failure", "out": "failure", "failure": "failure", "f": "fall", "fall": "fall"}


def placement_targets(task: str, episode: int, field: Any = None) -> dict[str, tuple[float, float]]:
    """Where the ball and the robot go for an episode (field m, the simulation's own scoring situations, the positions
    in turn); nothing fixed for a training situation."""
    if task != "scoring_test":
        return {}
    from tasks.field import FieldParams
    from tasks.soccer import SCORING_BALL_ANGLES_DEG, scoring_situation  # the simulation's: one declaration

    robot, ball = scoring_situation(field or FieldParams(), episode % len(SCORING_BALL_ANGLES_DEG))
    return {"ball": ball, "robot": robot[:2]}


def placement(task: str, episode: int, field: Any = None) -> str:
    """The operator's instruction for placing robot and ball before an episode, with the coordinates to put them at."""
    if task != "scoring_test":
        return f"[{task} situation {episode + 1}] place the robot and the ball anywhere on the field"
    from tasks.soccer import SCORING_BALL_ANGLES_DEG

    (bx, by), (rx, ry) = placement_targets(task, episode, field).values()
    n = len(SCORING_BALL_ANGLES_DEG)
    return (f"[scoring_test episode {episode + 1}] place the ball at position {episode % n + 1} of {n} "
            f"({bx:+.2f}, {by:+.2f}) m, the robot at ({rx:+.2f}, {ry:+.2f}) m facing the goal")


class OperatorConsole:
    """A person is the perception: prompts for the pose, the ball and the outcome on a terminal.

    Entries are in the field frame (origin at the centre spot, +x towards the goal the robot attacks, +y to its left,
    heading in degrees counter-clockwise from +x); "-" means "not seen" (the environment then holds its last
    estimate). End of input raises OperatorQuit. `input`/`output` default to stdin/stderr and are injectable.
    """

    def __init__(self, input: TextIO | None = None, output: TextIO | None = None, *, attempts: int = 5,
                 field: Any = None) -> None:
        self._in = input if input is not None else sys.stdin
        self._out = output if output is not None else sys.stderr
        self.attempts = attempts
        self.field = field  # a tasks.field.FieldParams, None for the default field: where the reset prompt's positions are

    def _ask(self, prompt: str) -> str:
        self._out.write(prompt)
        self._out.flush()
        from tasks.hardware.teleop import active_reader  # a keyboard teacher on this stream owns its reading

        teacher = active_reader(self._in)
        line = teacher.read_line(self._out) if teacher is not None else self._in.readline()
        if not line:
            raise OperatorQuit("operator console: end of input")
        text = line.strip()
        if text.lower() == "q":
            raise OperatorQuit("operator console: quit")
        return text

    def _numbers(self, prompt: str, n: int) -> tuple[float, ...] | None:
        for _ in range(self.attempts):
            text = self._ask(prompt)
            if text == "-":
                return None
            try:
                values = tuple(float(v) for v in text.replace(",", " ").split())
                if len(values) == n and all(math.isfinite(v) for v in values):
                    return values
            except ValueError:
                pass
            self.say(f"  expected {n} numbers separated by spaces, or '-'; got {text!r}")
        raise PerceptionError(f"operator console: no valid entry after {self.attempts} tries ({prompt.strip()})")

    def _event(self, prompt: str, default: str = "none") -> str:
        for _ in range(self.attempts):
            text = self._ask(prompt).lower()
            if text == "":
                return default
            if text in _EVENT_KEYS:
                return _EVENT_KEYS[text]
            self.say(f"  expected Enter, g (goal), o (out), f (fall) or n (none); got {text!r}")
        raise PerceptionError(f"operator console: no valid outcome after {self.attempts} tries")

    def say(self, message: str) -> None:
        self._out.write(message + "\n")
        self._out.flush()

    def _typing(self) -> contextlib.AbstractContextManager[None]:
        # With a keyboard teacher on the same terminal, keys are text for the whole exchange, not actions or e-stops.
        from tasks.hardware.teleop import active_reader

        teacher = active_reader(self._in)
        return teacher.line_mode() if teacher is not None else contextlib.nullcontext()

    def reset(self, task: str, episode: int) -> None:
        with self._typing():
            self._reset(task, episode)

    def measure(self) -> Measurement:
        with self._typing():
            return self._measure()

    def confirm_outcome(self, suggested: str) -> str:
        """Ask the operator to confirm an outcome detected from perception; returns the confirmed one."""
        with self._typing():
            return self._event(f"perception suggests '{suggested}': Enter to confirm, or n/g/o/f: ", default=suggested)

    def _reset(self, task: str, episode: int) -> None:
        self._ask(f"{placement(task, episode, self.field)}, then press Enter: ")

    def _measure(self) -> Measurement:
        pose = self._numbers("robot 'x y heading_deg' (m, m, deg) or '-': ", 3)
        ball = self._numbers("ball 'x y' (m) or '-': ", 2)
        outcome = self._event("event? Enter = none, g = goal, o = ball out, f = fall: ")
        robot_pose = None if pose is None else (pose[0], pose[1], math.radians(pose[2]))
        return Measurement(robot_pose=robot_pose, ball_xy=ball, fallen=outcome == "fall", outcome=outcome)

    def close(self) -> None:
        pass


# -- emulator ----------------------------------------------------------------------------------------------------------
class EmulatorPerception:
    """The emulator's served perception, over the same serial link as the commands (`PERCEIVE` -> `MEAS {json}`)."""

    def __init__(self, link: Any, *, timeout: float = 60.0) -> None:
        # `link` is a SerialTransmitter connected to the emulator; the simulation may need a moment per macro action.
        self.link, self.timeout = link, timeout
        self._rejected = 0

    def reset(self, task: str, episode: int) -> None:
        reply = self.link.request(f"RESET {task} {episode}", retry=True, timeout=self.timeout, expect="OK RESET")
        if reply != "OK RESET":
            raise PerceptionError(f"emulator: expected 'OK RESET' to RESET {task} {episode}, got {reply!r}")
        self._rejected = 0  # RESET starts the emulator's count again

    def measure(self) -> Measurement:
        reply = self.link.request("PERCEIVE", retry=True, timeout=self.timeout, expect="MEAS")
        word, _, rest = reply.partition(" ")
        if word != "MEAS":
            raise PerceptionError(f"emulator: expected 'MEAS {{...}}' to PERCEIVE, got {reply!r}")
        data = json.loads(rest)
        rejected = data.pop("rejected_holds", 0)
        last_hold = data.pop("last_hold_s", None)
        if rejected > self._rejected:
            self._rejected = rejected
            raise PerceptionError(
                f"emulator ignored an action held {last_hold:.2f} s (robot time) instead of about {ACTION_DURATION:g} s: "
                "do the speed-ups of the emulator and of the robot environment match?")
        try:
            return Measurement(**data)
        except (TypeError, ValueError) as e:
            raise PerceptionError(f"emulator: bad measurement {rest[:120]!r}: {e}") from e

    def close(self) -> None:
        pass
