"""The RoboSapien's four open-loop gait primitives as per-step actuator targets.

Each primitive is 3.2 s of scripted joint targets (like the toy's firmware) followed by a 0.4 s neutral pause: one
3.6 s macro action. The gait is a lateral rocking walk (README, "Gait"):

- both ankles roll together, ``tip * sin(phase)``, tipping the body onto one foot and lifting the other;
- the waist rolls the other way, ``-waist * sin(phase)``, keeping the heavy upper body over the stance foot;
- the hips pitch out of phase, ``-/+ stride * cos(phase)``: the stance hip carries the body forward (or backward)
  over its foot while the lifted leg swings;
- for turns the hip yaw joints do the same, ``+/- turn * cos(phase)``: the stance hip rotates the body about its foot.

Amplitudes ramp in and out with a raised cosine so every primitive starts and ends at the neutral stance. All motion
comes from position actuators and foot contacts.
"""

from __future__ import annotations

import json
import numbers
from dataclasses import asdict, dataclass, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from robosapien_io.checks import finite_float
from tasks.actions import ACTION_DURATION, ACTION_NAMES, MACRO_DURATION, check_action  # noqa: F401 (also re-exported)

# The gait writes these actuators; any other actuator in the model (a scene's) gets 0.
ACTUATOR_NAMES: tuple[str, ...] = (
    "waist_roll_act",
    "l_hip_yaw_act",
    "r_hip_yaw_act",
    "l_hip_pitch_act",
    "r_hip_pitch_act",
    "l_ankle_roll_act",
    "r_ankle_roll_act",
    "l_shoulder_pitch_act",
    "r_shoulder_pitch_act",
)

# time_scale stretches the 3.2 s gait; beyond 1.125 it would no longer fit into the 3.6 s macro action, and below 0.8
# the cycles get too fast for the feet to clear the floor (at 0.5 the turns reverse).
TIME_SCALE_MIN = 0.8
TIME_SCALE_MAX = MACRO_DURATION / ACTION_DURATION
# The most step cycles in an action, far beyond any walk: 16 make a cycle of 0.2 s (0.16 s at TIME_SCALE_MIN), while
# below 0.64 s (4 cycles at TIME_SCALE_MIN) the calibrated gait's feet no longer clear the floor; a cycle much shorter
# only aliases against the 5 ms physics step (and a count of 400 digits, which JSON reads, is no float).
MAX_CYCLES = 16


@dataclass(frozen=True)
class GaitParams:
    """Open-loop gait parameters (radians, cycles). Defaults are the calibrated values (README primitive table).

    The main displacement of each primitive is set by one field: ``stride_forward`` (walk_forward Δx),
    ``stride_backward`` (walk_backward Δx), ``turn`` (turn_right / turn_left Δyaw). ``tip`` and ``cycles`` shape every
    primitive and are best left alone when re-tuning to a real robot.
    """

    cycles: int = 4  # full left-right step cycles in the 3.2 s action; cycle period = 3.2 s * time_scale / cycles
    tip: float = 0.16  # ankle roll amplitude: how far the body tips onto the stance foot
    waist: float = 0.10  # waist roll amplitude, opposite to the tip
    stride_forward: float = 0.09  # hip pitch amplitude of walk_forward
    stride_backward: float = 0.065  # hip pitch amplitude of walk_backward
    turn: float = 0.065  # hip yaw amplitude of the turns
    swing_lag: float = 0.0  # phase lag of the hip swing behind the tip, in cycles (shifts when the swing happens)
    arm_swing: float = 0.15  # shoulder pitch amplitude, opposite to the same side's hip (cosmetic, small)
    ramp: float = 0.5  # raised-cosine ramp in and out of the amplitudes, in cycles

    def __post_init__(self) -> None:
        if isinstance(self.cycles, bool) or not isinstance(self.cycles, numbers.Integral) or not (
                1 <= self.cycles <= MAX_CYCLES):
            raise ValueError(f"GaitParams.cycles must be an int in [1, {MAX_CYCLES}], got {self.cycles!r}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name != "cycles" and not finite_float(value):
                raise ValueError(f"GaitParams.{f.name} must be a finite number, got {value!r}")
            if not isinstance(value, int | float):  # a numpy scalar: a plain number, as a run's config.json records it
                object.__setattr__(self, f.name, int(value) if f.name == "cycles" else float(value))
        for name in ("tip", "waist", "stride_forward", "stride_backward", "turn", "arm_swing"):
            if getattr(self, name) < 0:
                raise ValueError(f"GaitParams.{name} is an amplitude and must be >= 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.ramp <= self.cycles / 2:
            raise ValueError(f"GaitParams.ramp must be in [0, cycles/2] = [0, {self.cycles / 2}], got {self.ramp!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "gait params") -> GaitParams:
        """Defaults overridden by `data` (e.g. a real-robot calibration); unknown keys are an error naming `source`."""
        if not isinstance(data, dict):
            raise ValueError(f"{source}: expected an object of GaitParams fields, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{source}: unknown GaitParams field(s) {unknown}; expected some of {sorted(known)}")
        try:
            return cls(**data)
        except ValueError as err:
            raise ValueError(f"{source}: {err}") from err

    @classmethod
    def from_json(cls, path: str | Path) -> GaitParams:
        """GaitParams from a JSON file holding an object of (some of) the fields."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise ValueError(f"{path}: no such file (python -m tasks.sim2real CALIBRATION --out FILE writes one)") from None
        except (OSError, UnicodeDecodeError) as err:
            raise ValueError(f"{path}: cannot read it ({err})") from err
        except ValueError as err:  # not JSON, or an int of over 4300 digits
            raise ValueError(f"{path}: not valid JSON ({err})") from err
        return cls.from_dict(data, source=str(path))


def _actuator_columns(model: mujoco.MjModel) -> tuple[int, ...]:
    """Column of each of ACTUATOR_NAMES in model.ctrl, by exact name or, for attached models, a unique '/'-suffix."""
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or "" for i in range(model.nu)]
    columns = []
    for wanted in ACTUATOR_NAMES:
        if wanted in names:
            columns.append(names.index(wanted))
            continue
        matches = [i for i, n in enumerate(names) if n.endswith("/" + wanted) or n.endswith("-" + wanted)]
        if len(matches) != 1:
            raise ValueError(
                f"model: expected exactly one RoboSapien actuator named {wanted!r} (or '<prefix>/{wanted}'), "
                f"found {len(matches)}; actuators are {names}"
            )
        columns.append(matches[0])
    return tuple(columns)


def _check_time_scale(time_scale: float) -> float:
    if not (isinstance(time_scale, int | float | np.floating) and TIME_SCALE_MIN <= float(time_scale) <= TIME_SCALE_MAX):
        raise ValueError(f"time_scale must be in [{TIME_SCALE_MIN}, {TIME_SCALE_MAX}], got {time_scale!r}")
    return float(time_scale)


def _envelope(t: np.ndarray, duration: float, ramp_time: float) -> np.ndarray:
    """1 in the middle of the action, raised-cosine ramps of ramp_time at both ends, 0 outside [0, duration]."""
    env = np.ones_like(t)
    if ramp_time > 0:
        up = np.clip(t / ramp_time, 0.0, 1.0)
        down = np.clip((duration - t) / ramp_time, 0.0, 1.0)
        env = 0.5 - 0.5 * np.cos(np.pi * np.minimum(up, down))
    env[(t < 0) | (t >= duration)] = 0.0
    return env


def joint_targets(action: int, t: np.ndarray, params: GaitParams, time_scale: float = 1.0) -> np.ndarray:
    """Targets (len(t), len(ACTUATOR_NAMES)) at times t (s) since the start of the macro action."""
    duration = ACTION_DURATION * time_scale
    period = duration / params.cycles
    phase = 2 * np.pi * t / period
    env = _envelope(t, duration, params.ramp * period)
    tip = env * np.sin(phase)
    swing = env * np.cos(phase - 2 * np.pi * params.swing_lag)

    stride = {0: params.stride_forward, 1: -params.stride_backward}.get(action, 0.0)
    # Right turn is clockwise seen from above (negative yaw).
    turn = {2: -params.turn, 3: params.turn}.get(action, 0.0)

    q = np.zeros((t.shape[0], len(ACTUATOR_NAMES)))
    q[:, 0] = -params.waist * tip  # waist_roll
    q[:, 1] = turn * swing  # l_hip_yaw
    q[:, 2] = -turn * swing  # r_hip_yaw
    q[:, 3] = -stride * swing  # l_hip_pitch
    q[:, 4] = stride * swing  # r_hip_pitch
    q[:, 5] = params.tip * tip  # l_ankle_roll
    q[:, 6] = params.tip * tip  # r_ankle_roll
    arm = np.sign(stride) * params.arm_swing * swing  # each arm swings against its own side's leg
    q[:, 7] = arm  # l_shoulder_pitch
    q[:, 8] = -arm  # r_shoulder_pitch
    return q


@lru_cache(maxsize=256)
def _cached_ctrl(
    columns: tuple[int, ...], nu: int, timestep: float, action: int, params: GaitParams, time_scale: float
) -> np.ndarray:
    n_steps = round(MACRO_DURATION / timestep)
    # Row k is applied during step k, i.e. from t = k * dt.
    t = np.arange(n_steps) * timestep
    ctrl = np.zeros((n_steps, nu))
    ctrl[:, list(columns)] = joint_targets(action, t, params, time_scale)
    ctrl.setflags(write=False)
    return ctrl


def macro_ctrl(model: mujoco.MjModel, action: int, *, params: GaitParams = GaitParams(), time_scale: float = 1.0) -> np.ndarray:
    """Actuator targets (n_steps, model.nu) for one 3.6 s macro action, one row per physics step.

    n_steps = round(3.6 / model.opt.timestep). time_scale stretches the 3.2 s gait (timing jitter); the rest of the
    3.6 s is neutral stance. Actuators not belonging to the RoboSapien get 0.
    """
    action = check_action(action)
    time_scale = _check_time_scale(time_scale)
    if not isinstance(params, GaitParams):
        raise ValueError(f"params must be a GaitParams, got {type(params).__name__}")
    ctrl = _cached_ctrl(_actuator_columns(model), model.nu, float(model.opt.timestep), action, params, time_scale)
    return ctrl.copy()


def neutral_ctrl(model: mujoco.MjModel) -> np.ndarray:
    """The standing targets (model.nu,), equal to the ``home`` keyframe's ctrl: every robot joint at 0."""
    _actuator_columns(model)  # fails clearly if the robot is missing
    return np.zeros(model.nu)
