"""Calibration on the real robot: measure each primitive's displacement, write it as JSON, read it back.

    python -m tasks.hardware.cli calibrate --robot serial:///dev/ttyUSB0 --out calib.json [--repeats 5]
        [--tracker 'overhead:0?calib=field.json']

For each action and repetition the operator puts the robot on the start mark, the robot runs the macro action
(3.2 s + STOP + 0.4 s), and the operator enters the displacement in the robot's START frame (x forward, y left, metres)
and the change of heading (degrees, counter-clockwise positive): the same frame and units as the simulation's primitive
table (`python -m tasks.calibrate`), so `tasks.gait.GaitParams` can be re-tuned from `load_calibration(path)`.

File (schema "robosapien-calibration/1"): {"schema", "created", "robot", "hold_s", "pause_s", "units", "frame",
"measured_by", "primitives": {action: {"samples": [{"dx", "dy", "dyaw"}, ...], "mean": {...}, "std": {...}}}} for all
four actions. It is written atomically (temporary file + rename) and validated on load.

With a pose source (`--tracker overhead:SOURCE?calib=FILE`, the overhead camera) nothing is typed and no mark is
needed: the source reads the robot's pose before and after each action, and the displacement is taken in the first
pose's frame. The repetitions then go round the four actions (forward, backward, right, left, again), so the robot
stays where it was put (a round moves it about 5 cm); the operator is asked only to move it back towards the middle
when it comes within `EDGE_MARGIN_M` of a line, to stand it up after a fall, or to bring its marker into view. The file
records how it was measured (`measured_by`: "operator" or the source's spec).

Measuring takes a while (five repetitions of four actions, each placed and measured by hand), so every accepted sample
is saved at once to a progress file beside the output (`calib.json.partial`, schema "robosapien-calibration-partial/1":
the samples so far, the hold and pause they were taken with). Quitting, Ctrl-C or a lost link keep it; the same
command continues from it, and the progress file is removed once the calibration is written.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import sys
from pathlib import Path
from typing import Any, TextIO

from robosapien_io import atomic
from robosapien_io.checks import finite_number
from tasks.field import FieldParams
from tasks.hardware.errors import CalibrationError, OperatorQuit
from tasks.hardware.executor import ACTIONS, ActionExecutor
from tasks.state import pose_displacement

SCHEMA = "robosapien-calibration/1"
PARTIAL_SCHEMA = "robosapien-calibration-partial/1"
KEYS = ("dx", "dy", "dyaw")
UNITS = {"dx": "m", "dy": "m", "dyaw": "deg"}
FRAME = "robot's pose at the start of the action: x forward, y left; yaw counter-clockwise"
_MEAN_TOLERANCE = 1e-6
BY_OPERATOR = "operator"  # `measured_by` of samples typed in from a tape measure
# A tracked calibration asks for the robot to be moved back once it is this close to a line (m): a walk covers 13 cm,
# the feet reach 7 cm ahead of the trunk, and the overhead tracker's marker must stay well inside the picture.
EDGE_MARGIN_M = 0.35
# The largest displacement a calibration holds (m, m, deg per macro action), and why: a primitive moves the 35 cm toy
# 10-20 cm or turns it 20-40 deg; a metre in the 3.6 s is five times the longest walk, more than the toy covers
# however its gait is tuned, and refuses a length typed in centimetres (12 for 0.12 m); a change of heading is at most
# a half turn either way (a tracker's is wrapped to [-180, 180) by `tasks.state.pose_displacement`; one typed in may
# read +180). The world model predicts with these numbers (`odometry_from_calibration`): at 1e6 m its belief was NaN.
MAX_DISPLACEMENT = {"dx": 1.0, "dy": 1.0, "dyaw": 180.0}
# The least a primitive moves the robot (m for the walks, deg for the turns), a quarter of the least its nominal gait
# and the variation box give (about 12 cm, 20 deg): a tracked repetition below it is a robot that did not take the
# command (asleep, out of the transmitter's range, flat batteries), whose zeros would calibrate a robot that never
# moves.
MIN_WALK_M, MIN_TURN_DEG = 0.03, 5.0
# Each primitive's main displacement, the way it must go, and the least it must be (the robot's egocentric frame:
# x forward, yaw counter-clockwise seen from above): a mean the other way is a sign typed wrong or the commands sent
# to the wrong primitives, and one too small is a robot that did not move.
_MAIN_MOTION = {"walk_forward": ("dx", 1, MIN_WALK_M), "walk_backward": ("dx", -1, MIN_WALK_M),
                "turn_right": ("dyaw", -1, MIN_TURN_DEG), "turn_left": ("dyaw", 1, MIN_TURN_DEG)}
_MOVES = "a primitive moves the robot 10-20 cm"
_DISPLACEMENT_WHY = {"dx": _MOVES, "dy": _MOVES, "dyaw": "a half turn either way"}


def _stats(samples: list[dict[str, float]]) -> tuple[dict[str, float], dict[str, float]]:
    n = len(samples)
    mean = {k: sum(s[k] for s in samples) / n for k in KEYS}
    std = {k: math.sqrt(sum((s[k] - mean[k]) ** 2 for s in samples) / (n - 1)) if n > 1 else 0.0 for k in KEYS}
    return mean, std


def build_calibration(samples: dict[str, list[dict[str, float]]], *, robot: str = "", hold_s: float = 3.2,
                      pause_s: float = 0.4, measured_by: str = BY_OPERATOR) -> dict[str, Any]:
    """The calibration document for measured samples (all four actions, at least one sample each)."""
    primitives = {}
    for action in ACTIONS:
        rows = samples.get(action) or []
        if not rows:
            raise CalibrationError(f"calibration: no samples for {action}")
        mean, std = _stats(rows)
        primitives[action] = {"samples": [dict(r) for r in rows], "mean": mean, "std": std}
    return {"schema": SCHEMA, "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"), "robot": robot,
            "hold_s": hold_s, "pause_s": pause_s, "units": dict(UNITS), "frame": FRAME, "measured_by": measured_by,
            "primitives": primitives}


def _ask(inp: TextIO, out: TextIO, prompt: str) -> str:
    out.write(prompt)
    out.flush()
    line = inp.readline()
    if not line:
        raise OperatorQuit("calibration: end of input")
    text = line.strip()
    if text.lower() == "q":
        raise OperatorQuit("calibration: quit")
    return text


def partial_path(out: str | Path) -> Path:
    """The progress file of a calibration being written to `out`."""
    out = Path(out)
    return out.with_name(out.name + ".partial")


def load_partial(path: str | Path, *, hold_s: float, pause_s: float, measured_by: str = BY_OPERATOR,
                 robot: str | None = None) -> dict[str, list[dict[str, float]]]:
    """The samples a progress file holds (none if there is no file); CalibrationError names the file and field, or a
    hold or pause other than this run's (samples of another timing are other primitives), the other way of
    measuring: typed in, or read by a tracker (a file written before `measured_by` existed was typed in), or, where
    `robot` is given, another robot URL (a rehearsal on the emulator continued on the real robot would mix the two)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return {a: [] for a in ACTIONS}
    except (OSError, ValueError) as e:  # ValueError: not UTF-8, not JSON, or an int of over 4300 digits
        raise CalibrationError(f"{path}: cannot read the calibration in progress ({e}); remove it to start "
                               "again") from None
    if not isinstance(data, dict) or data.get("schema") != PARTIAL_SCHEMA:
        raise CalibrationError(f"{path}: schema: expected {PARTIAL_SCHEMA!r}; remove the file to start again")
    for key, value in (("hold_s", hold_s), ("pause_s", pause_s)):
        if data.get(key) != value:
            raise CalibrationError(f"{path}: {key}: its samples were taken with {data.get(key)!r} s, this run "
                                   f"times {value!r} s; remove the file to start again")
    taken_on = data.get("robot")
    if robot is not None and taken_on is not None and taken_on != robot:
        raise CalibrationError(f"{path}: robot: its samples were taken through {taken_on!r}, this run drives "
                               f"{robot!r}; calibrate through the same --robot (the same robot on a renamed port: set "
                               f"\"robot\" in this file to the new URL), or remove the file to start again")
    # Typed and tracked samples are not mixed; tracked ones continue under any spec of the tracker (the same camera
    # and field named by another path, or with another timeout), and the file records the last run's.
    was = data.get("measured_by", BY_OPERATOR)
    if (was == BY_OPERATOR) != (measured_by == BY_OPERATOR):
        raise CalibrationError(f"{path}: measured_by: its samples were measured by {was!r}, this run measures by "
                               f"{measured_by!r}; measure the same way, or remove the file to start again")
    samples = data.get("samples")
    if not isinstance(samples, dict) or set(samples) - set(ACTIONS):
        raise CalibrationError(f"{path}: samples: expected an object with lists for {list(ACTIONS)}")
    rows = {}
    for action in ACTIONS:
        listed = samples.get(action, [])
        if not isinstance(listed, list):
            raise CalibrationError(f"{path}: samples.{action}: expected a list of {{dx, dy, dyaw}}")
        rows[action] = [_triple(f"{path}: samples.{action}[{i}]", r) for i, r in enumerate(listed)]
    return rows


def run_calibration(executor: ActionExecutor, *, repeats: int = 5, input: TextIO | None = None,
                    output: TextIO | None = None, robot: str = "", attempts: int = 5,
                    progress: str | Path | None = None, pose_source: Any = None,
                    measured_by: str | None = None, field: FieldParams | None = None) -> dict[str, Any]:
    """Run `repeats` of each action and measure each; returns the calibration document.

    Without `pose_source` the operator puts the robot on the start mark and types each displacement in. With one
    (a `PerceptionSource` whose measurements hold `robot_pose`, e.g. `tasks.hardware.tracker.open_tracker(spec)`)
    the displacement is read from the poses before and after the action (the module docstring); `measured_by` (default
    the source's `name`) is recorded in the file. With `progress` (a progress file, `partial_path(out)`), the samples it
    holds are kept (one of another robot URL, timing or way of measuring is refused: `load_partial`) and only the
    missing repetitions are run, and each new sample is saved to it atomically as soon as it is measured; the
    calibration takes the first `repeats` samples of each action."""
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"repeats: expected a whole number >= 1, got {repeats!r}")
    inp = input if input is not None else sys.stdin
    out = output if output is not None else sys.stderr
    if pose_source is None:
        by = BY_OPERATOR
    else:
        by = measured_by or str(getattr(pose_source, "name", "a pose source"))
    samples: dict[str, list[dict[str, float]]] = {a: [] for a in ACTIONS}
    if progress is not None:
        samples = load_partial(progress, hold_s=executor.hold_s, pause_s=executor.pause_s, measured_by=by,
                               robot=robot or None)
        done = sum(min(len(rows), repeats) for rows in samples.values())
        if done:
            out.write(f"continuing from {progress}: {done} of {repeats * len(ACTIONS)} measurements already taken\n")

    def keep(action: str, sample: dict[str, float]) -> None:
        samples[action].append(sample)
        if progress is not None:  # a quit, Ctrl-C or a lost link later keeps this measurement
            atomic.write_json(progress, {"schema": PARTIAL_SCHEMA, "robot": robot, "hold_s": executor.hold_s,
                                         "pause_s": executor.pause_s, "measured_by": by, "samples": samples},
                              sort_keys=False)

    if pose_source is None:  # action by action: each repetition starts from the mark
        order = [(a, k) for a in ACTIONS for k in range(repeats)]
    else:  # round after round: the displacements of a round nearly cancel, so the robot stays where it was put
        order = [(a, k) for k in range(repeats) for a in ACTIONS]
    pose = None  # tracked: the pose the last action ended in, where the robot still stands
    field = field or FieldParams()
    for action, k in order:
        if k < len(samples[action]):
            continue
        tag = f"[{action} {k + 1}/{repeats}]"
        index = ACTIONS.index(action)
        if pose_source is None:
            keep(action, _typed_sample(executor, index, inp, out, tag, attempts))
        else:
            sample, pose = _tracked_sample(executor, index, pose_source, inp, out, tag, attempts, field, pose)
            keep(action, sample)
    # The first `repeats` of each: a progress file of a run that asked for more keeps its extra samples, unused.
    return build_calibration({a: rows[:repeats] for a, rows in samples.items()}, robot=robot, hold_s=executor.hold_s,
                             pause_s=executor.pause_s, measured_by=by)


def _typed_sample(executor: ActionExecutor, index: int, inp: TextIO, out: TextIO, tag: str,
                  attempts: int) -> dict[str, float]:
    _ask(inp, out, f"{tag} put the robot on the start mark, then press Enter (q quits): ")
    executor.execute(index)
    for _ in range(attempts):
        text = _ask(inp, out, f"{tag} measured 'dx dy dyaw' (m forward, m left, deg counter-clockwise): ")
        try:
            values = [float(v) for v in text.replace(",", " ").split()]
        except ValueError:
            values = []
        if len(values) == 3 and all(math.isfinite(v) for v in values):
            try:  # refused here, not after the last measurement, when the file could not be written
                sample = _triple("measured", dict(zip(KEYS, values, strict=True)))
            except CalibrationError as e:  # e.g. centimetres typed for metres
                out.write(f"  {e}\n")
                continue
            if (problem := _wrong_way(ACTIONS[index], sample)) is None:
                return sample
            out.write(f"  {problem} (a sign typed wrong?)\n")
            continue
        out.write(f"  expected three numbers, e.g. '0.12 -0.01 2.5'; got {text!r}\n")
    raise CalibrationError(f"calibration: no valid measurement for {tag} after {attempts} tries")


def displacement(before: Any, after: Any) -> dict[str, float]:
    """A calibration sample, {dx, dy, dyaw}: `tasks.state.pose_displacement` of two poses (x, y, heading rad)."""
    return dict(zip(KEYS, pose_displacement(before, after).tolist(), strict=True))


def _near_line(pose: Any, field: FieldParams) -> bool:
    return abs(pose[0]) > field.half_length - EDGE_MARGIN_M or abs(pose[1]) > field.half_width - EDGE_MARGIN_M


def _standing_pose(pose_source: Any, inp: TextIO, out: TextIO, tag: str, attempts: int,
                   field: FieldParams) -> tuple[float, float, float]:
    """The robot's pose, asking the operator until the source sees it standing away from the lines."""
    for _ in range(attempts):
        m = pose_source.measure()
        if m.fallen:
            problem = "the robot is down: stand it up"
        elif m.robot_pose is None:
            problem = "the pose source does not see the robot: bring its marker into view"
        elif _near_line(m.robot_pose, field):
            x, y, _ = m.robot_pose
            problem = f"the robot is at ({x:+.2f}, {y:+.2f}) m, near a line: move it towards the middle"
        else:
            return m.robot_pose
        _ask(inp, out, f"{tag} {problem}, then press Enter (q quits): ")
    raise CalibrationError(f"calibration: no pose to start {tag} from after {attempts} tries")


def _wrong_way(action: str, sample: dict[str, float]) -> str | None:
    """None where `sample` moves the robot the primitive's way by at least its least (`_MAIN_MOTION`), else what is
    wrong ("dx: walk_backward must move the robot backward ...")."""
    key, sign, least = _MAIN_MOTION[action]
    if sign * sample[key] >= least:
        return None
    way = ("forward" if sign > 0 else "backward") if key == "dx" else (
        "clockwise (negative)" if sign < 0 else "counter-clockwise (positive)")
    return f"{key}: {action} must move the robot {way} by at least {least:g} {UNITS[key]}, got {sample[key]!r}"


def _moved(action: str, sample: dict[str, float]) -> bool:
    """Whether a measured displacement is one the primitive makes at all (`MIN_WALK_M`, `MIN_TURN_DEG`)."""
    if action.startswith("turn"):
        return abs(sample["dyaw"]) >= MIN_TURN_DEG
    return math.hypot(sample["dx"], sample["dy"]) >= MIN_WALK_M


def _tracked_sample(executor: ActionExecutor, index: int, pose_source: Any, inp: TextIO, out: TextIO, tag: str,
                    attempts: int, field: FieldParams,
                    before: Any = None) -> tuple[dict[str, float], tuple[float, float, float]]:
    """One repetition measured by the pose source: (the displacement, the pose it ended in). `before` is where the
    robot stands (the last action's end pose, still valid: nothing moves it between actions, so reading it again would
    only cost frames), or None to measure it."""
    for _ in range(attempts):
        if before is None or _near_line(before, field):
            before = _standing_pose(pose_source, inp, out, tag, attempts, field)
        executor.execute(index)
        m = pose_source.measure()
        if m.robot_pose is not None and not m.fallen:
            sample = displacement(before, m.robot_pose)
            out.write(f"{tag} dx {sample['dx']:+.3f} m  dy {sample['dy']:+.3f} m  dyaw {sample['dyaw']:+.1f} deg\n")
            if not _moved(ACTIONS[index], sample):
                _ask(inp, out, f"{tag} the robot did not move: is it awake, in the transmitter's range, its batteries "
                               "charged? Not counted; press Enter to run it again (q quits): ")
            elif (problem := _wrong_way(ACTIONS[index], sample)) is not None:
                out.write(f"{tag} {problem}: the robot made another primitive (is the bridge sending the right "
                          "codes?); not counted\n")
            elif all(abs(sample[k]) <= MAX_DISPLACEMENT[k] for k in KEYS):
                return sample, m.robot_pose
            else:
                # The robot was moved, or the tracker took something else for its marker: no primitive moves it this
                # far (and a calibration holding it could not be written).
                out.write(f"{tag} more than {MAX_DISPLACEMENT['dx']:g} m, farther than a primitive moves the robot: "
                          "not counted\n")
        else:
            # A fall or a lost marker: this repetition measured nothing; it is run again from wherever the robot is.
            out.write(f"{tag} {'the robot fell' if m.fallen else 'the robot was not seen after the action'}: "
                      "not counted\n")
        before = None
    raise CalibrationError(f"calibration: no valid measurement for {tag} after {attempts} tries")


def write_calibration(path: str | Path, calibration: dict[str, Any]) -> Path:
    """Validate, then write atomically (a reader never sees half a file)."""
    path = Path(path)
    validate_calibration(calibration, str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_json(path, calibration, sort_keys=False)
    return path


def _number(where: str, value: Any) -> int | float:
    if not finite_number(value):  # an int of 400 digits too, which the caller's bound refuses
        raise CalibrationError(f"{where}: expected a finite number, got {value!r}")
    return value


def _triple(where: str, value: Any, *, spread: bool = False) -> dict[str, float]:
    """{dx, dy, dyaw} as floats within `MAX_DISPLACEMENT`, or a `spread` (a standard deviation) of such values: at most
    the width of their range (its sign is the caller's to check)."""
    if not isinstance(value, dict) or set(value) != set(KEYS):
        raise CalibrationError(f"{where}: expected an object with exactly {list(KEYS)}, got {value!r}")
    out = {}
    for k in KEYS:
        v, bound = _number(f"{where}.{k}", value[k]), MAX_DISPLACEMENT[k]
        if spread and v > 2 * bound:
            raise CalibrationError(f"{where}.{k}: a spread must be <= {2 * bound:g} {UNITS[k]} (the width of "
                                   f"[-{bound:g}, {bound:g}]), got {v!r}")
        if not spread and abs(v) > bound:
            raise CalibrationError(f"{where}.{k}: expected a number in [-{bound:g}, {bound:g}] {UNITS[k]} "
                                   f"({_DISPLACEMENT_WHY[k]}), got {v!r}")
        out[k] = float(v)
    return out


def validate_calibration(data: Any, source: str = "calibration") -> dict[str, dict[str, float]]:
    """Check a calibration document; returns the means per action. CalibrationError names file and field."""
    if not isinstance(data, dict):
        raise CalibrationError(f"{source}: expected a JSON object, got {type(data).__name__}")
    if data.get("schema") != SCHEMA:
        raise CalibrationError(f"{source}: schema: expected {SCHEMA!r}, got {data.get('schema')!r}")
    if data.get("units") != UNITS:
        raise CalibrationError(f"{source}: units: expected {UNITS}, got {data.get('units')!r}")
    by = data.get("measured_by", BY_OPERATOR)  # absent in files written before it existed: typed in
    if not isinstance(by, str) or not by:
        raise CalibrationError(f"{source}: measured_by: expected {BY_OPERATOR!r} or a pose source's spec, got {by!r}")
    prims = data.get("primitives")
    if not isinstance(prims, dict):
        raise CalibrationError(f"{source}: primitives: expected an object with {list(ACTIONS)}")
    missing, extra = sorted(set(ACTIONS) - set(prims)), sorted(set(prims) - set(ACTIONS))
    if missing or extra:
        raise CalibrationError(f"{source}: primitives: missing {missing}, unknown {extra}; expected {list(ACTIONS)}")
    means = {}
    for action in ACTIONS:
        where = f"{source}: primitives.{action}"
        entry = prims[action]
        if not isinstance(entry, dict):
            raise CalibrationError(f"{where}: expected an object with samples, mean, std")
        samples = entry.get("samples")
        if not isinstance(samples, list) or not samples:
            raise CalibrationError(f"{where}.samples: expected a non-empty list of {{dx, dy, dyaw}}")
        rows = [_triple(f"{where}.samples[{i}]", s) for i, s in enumerate(samples)]
        mean = _triple(f"{where}.mean", entry.get("mean"))
        std = _triple(f"{where}.std", entry.get("std"), spread=True)
        if min(std.values()) < 0:
            raise CalibrationError(f"{where}.std: a spread must be >= 0, got {std}")
        expected, _ = _stats(rows)
        for k in KEYS:
            if abs(mean[k] - expected[k]) > _MEAN_TOLERANCE * max(1.0, abs(expected[k])):
                raise CalibrationError(f"{where}.mean.{k}: {mean[k]} is not the mean of the samples ({expected[k]}); "
                                       "was the file edited by hand?")
        if (problem := _wrong_way(action, mean)) is not None:
            raise CalibrationError(f"{where}.mean.{problem}; a sign typed wrong, or a robot that did not move")
        means[action] = mean
    for key in ("hold_s", "pause_s"):  # absent in files written before they existed
        if key in data:
            value = data[key]
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value <= 60:
                raise CalibrationError(f"{source}: {key}: expected the seconds the executor timed, in (0, 60], "
                                       f"got {value!r}")
    return means


def read_calibration(path: str | Path) -> Any:
    """The calibration file's JSON document, unchecked (`validate_calibration` checks it); CalibrationError if it
    cannot be read."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise CalibrationError(f"{path}: calibration file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CalibrationError(f"{path}: cannot read the calibration file: {e}") from None
    try:
        return json.loads(text)
    except ValueError as e:  # not JSON, or an int of over 4300 digits
        raise CalibrationError(f"{path}: not valid JSON: {e}") from None


def load_calibration(path: str | Path) -> dict[str, dict[str, float]]:
    """Mean displacement per action: {action: {"dx": m, "dy": m, "dyaw": deg}} (robot's start frame)."""
    path = Path(path)
    return validate_calibration(read_calibration(path), str(path))


def odometry_from_calibration(data: Any, source: str = "calibration") -> dict:
    """The world model's odometry table (`tasks.perception.world_model.Odometry`: action index -> (mean, spread) of
    dx, dy in m and dyaw in rad) from a calibration document: the robot's own primitives as measured."""
    validate_calibration(data, source)
    table = {}
    for index, action in enumerate(ACTIONS):
        mean, std = data["primitives"][action]["mean"], data["primitives"][action]["std"]  # validated above
        table[index] = ((mean["dx"], mean["dy"], math.radians(mean["dyaw"])),
                        (std["dx"], std["dy"], math.radians(std["dyaw"])))
    return table


def load_odometry(path: str | Path) -> dict:
    """`odometry_from_calibration` of the calibration file at `path` (`calibrate --out`)."""
    path = Path(path)
    return odometry_from_calibration(read_calibration(path), str(path))
