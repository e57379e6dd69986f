"""Seeded physics variation (domain randomisation) for the soccer tasks.

Each field is a relative spread `v >= 0`: at every reset the task draws a scale uniformly from [1 - v, 1 + v] (seeded by
the task's RNG) for friction, ball mass, ball damping and actuator strength, and per action for the gait's timing.
The noise fields are standard deviations added to the measurements the world model fuses (tasks/soccer.py: the
camera's egocentric detections, or field-frame measurements of the robot and the ball), at most `MAX_NOISE`. All zero
is nominal physics, the default. `PRESETS` names realistic gaps between the simulation and a real robot, each with its
reasoning; `load_variation(NAME|FILE)` loads one.

Masses change the model's derived constants (the bodies' inverse weights, which set how soft the contact solver makes
each contact), so `PhysicsScaler.apply` recomputes them with `mujoco.mj_setConst`: without that, a ball whose mass
was scaled kept the compiled ball's contact softness and the simulation diverged ("bad QVEL").
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robosapien_io.checks import finite_number
from tasks.field import FieldParams

# How a scale is drawn from [1 - v, 1 + v]: uniformly (training), or at one of its two ends (stress tests).
DRAWS = ("uniform", "extremes")
MAX_TIMING_JITTER = 0.125  # a slower gait would not fit in the 3.6 s macro action (tasks.gait.TIME_SCALE_MAX)
# The largest accepted spread of each physical factor, and why (benchmarks/bench_stress.py runs the box's corners):
# - friction and actuator strength +-50 %: the robot does not fall anywhere in that box (bench_stress.py's corners),
#   but it walks much less at its worst corner: at friction x1.5 with actuators x0.5 a walk_forward goes 2.4 cm, a
#   walk_backward 0.4 cm and a turn 16 degrees, against 12.1, 8.2 and 32 nominal (each factor alone: friction x1.5
#   7.9 cm, actuators x0.5 5.8 cm; `python benchmarks/bench_primitives_variation.py`, 2026-12-18); much weaker
#   motors are a different robot, which falls in half its episodes;
# - ball mass +-50 %: balls of the same size from a hollow toy ball to a solid one (0.5-1.5x nominal);
# - ball damping +-90 %: it only sets how far a pushed ball rolls, harmless over the whole range;
# - timing: the gait must fit in the 3.6 s macro action.
MAX_SPREAD = {"friction": 0.5, "ball_mass": 0.5, "ball_damping": 0.9, "actuator_strength": 0.5,
              "timing_jitter": MAX_TIMING_JITTER}
# The largest accepted measurement noise (a standard deviation), and why: a larger one means nothing more (and a huge
# one overflowed the world model's arithmetic):
# - position: the field's length, goal to goal; noise beyond it no longer says where on the field anything is;
# - heading: half a turn; beyond it the heading is no better known than not at all.
MAX_NOISE = {"position_noise": FieldParams().length, "heading_noise": math.pi}
_NOISE_BOUND = {"position_noise": "m, the field's length", "heading_noise": "rad, half a turn"}


@dataclass(frozen=True)
class Variation:
    friction: float = 0.0  # all geoms' sliding friction
    ball_mass: float = 0.0
    ball_damping: float = 0.0
    actuator_strength: float = 0.0  # position gains (kp) and force limits of every actuator
    timing_jitter: float = 0.0  # the gait's duration, drawn per action
    position_noise: float = 0.0  # m, std of noise on robot, ball and post positions
    heading_noise: float = 0.0  # rad, std of noise on the robot's heading

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not finite_number(value):  # an int of 400 digits too, which its bound below refuses
                raise ValueError(f"variation.{f.name} must be a finite number, got {value!r}")
            if value < 0:
                raise ValueError(f"variation.{f.name} must be >= 0, got {value!r}")
            if f.name in MAX_SPREAD and value > MAX_SPREAD[f.name]:
                why = " (the gait's time_scale range is [0.8, 1.125])" if f.name == "timing_jitter" else ""
                raise ValueError(f"variation.{f.name} must be <= {MAX_SPREAD[f.name]} (a relative spread){why}, "
                                 f"got {value!r}")
            if f.name in MAX_NOISE and value > MAX_NOISE[f.name]:
                raise ValueError(f"variation.{f.name} must be <= {MAX_NOISE[f.name]:.4g} ({_NOISE_BOUND[f.name]}: a "
                                 f"larger noise means nothing more), got {value!r}")
            if not isinstance(value, int | float):  # a numpy scalar: a plain float, as a run's config.json records it
                object.__setattr__(self, f.name, float(value))

    @classmethod
    def coerce(cls, value: Variation | dict[str, Any] | str | Path | None) -> Variation:
        """Accept a Variation, a dict of its fields, a preset name or JSON file (`load_variation`), or None."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, str | Path):
            return load_variation(value)
        if isinstance(value, dict):
            known = {f.name for f in dataclasses.fields(cls)}
            unknown = sorted(set(value) - known)
            if unknown:
                raise ValueError(f"variation: unknown field(s) {unknown}; expected some of {sorted(known)}")
            return cls(**value)
        raise ValueError(f"variation must be a Variation, a dict or None, got {type(value).__name__}")

    @property
    def is_nominal(self) -> bool:
        return all(getattr(self, f.name) == 0 for f in dataclasses.fields(self))


def check_draw(draw: str) -> str:
    if draw not in DRAWS:
        raise ValueError(f"variation draw must be one of {list(DRAWS)}, got {draw!r}")
    return draw


def draw_scale(rng: np.random.RandomState, spread: float, draw: str = "uniform") -> float:
    """A scale in [1 - spread, 1 + spread] (or one of its ends); exactly 1, and no RNG draw, when the spread is 0."""
    if spread == 0:
        return 1.0
    if check_draw(draw) == "extremes":
        return 1.0 + spread if rng.randint(2) else 1.0 - spread
    return float(rng.uniform(1.0 - spread, 1.0 + spread))


class PhysicsScaler:
    """Remembers a model's nominal parameters and applies scaled copies of them at each reset."""

    def __init__(self, model: Any) -> None:
        m = model
        self._friction = m.geom_friction[:, 0].copy()
        self._ball_body = m.body("ball").id
        self._ball_mass = float(m.body_mass[self._ball_body])
        self._ball_inertia = m.body_inertia[self._ball_body].copy()
        dof = m.jnt_dofadr[m.joint("ball_root").id]
        self._ball_dofs = slice(dof, dof + 6)
        self._ball_damping = m.dof_damping[self._ball_dofs].copy()
        self._gain = m.actuator_gainprm[:, 0].copy()
        self._bias = m.actuator_biasprm[:, 1].copy()
        self._force = m.actuator_forcerange.copy()

    def apply(self, model: Any, data: Any, variation: Variation, rng: np.random.RandomState,
              draw: str = "uniform") -> dict[str, float]:
        """Write scaled parameters into `model` (an MjModel); returns the scales drawn.

        `data` (an MjData of the model) is scratch for `mj_setConst`: its state is overwritten, so call this before
        placing the robot and the ball.
        """
        scales = {name: draw_scale(rng, getattr(variation, name), draw)
                  for name in ("friction", "ball_mass", "ball_damping", "actuator_strength")}
        self.apply_scales(model, data, scales)
        return scales

    def apply_scales(self, model: Any, data: Any, scales: dict[str, float]) -> None:
        """Write the nominal parameters times `scales` into `model` and recompute the constants that depend on them."""
        model.geom_friction[:, 0] = self._friction * scales["friction"]
        model.body_mass[self._ball_body] = self._ball_mass * scales["ball_mass"]
        model.body_inertia[self._ball_body] = self._ball_inertia * scales["ball_mass"]
        model.dof_damping[self._ball_dofs] = self._ball_damping * scales["ball_damping"]
        # A position actuator's force is kp * (target - q): scale kp in the gain and the bias together.
        model.actuator_gainprm[:, 0] = self._gain * scales["actuator_strength"]
        model.actuator_biasprm[:, 1] = self._bias * scales["actuator_strength"]
        model.actuator_forcerange[:] = self._force * scales["actuator_strength"]
        # The inverse weights (body_invweight0, dof_invweight0) follow the masses; the contact solver's impedance is
        # scaled by them. Gains, force ranges, friction and damping enter no derived constant.
        import mujoco

        mujoco.mj_setConst(model, data)


# -- named presets: realistic gaps between the simulation and a real RoboSapien ------------------------------------------
# Each preset is a Variation and the reason for its numbers. `load_variation` takes a preset's name or a JSON file of
# Variation fields (a preset name may also be given as {"preset": NAME} with fields that override it).
PRESETS: dict[str, tuple[Variation, str]] = {
    "nominal": (Variation(), "the model as calibrated: no variation"),
    "friction": (Variation(friction=0.3),
                 "carpets differ: sliding friction +-30 % (the robot walks without a fall over this range, its steps "
                 "up to 21 % shorter or 13 % longer: benchmarks/bench_primitives_variation.py)"),
    "ball": (Variation(ball_mass=0.3, ball_damping=0.5),
             "another ball: mass +-30 % (a 40-75 g ball of the same size) and rolling resistance +-50 %"),
    "actuators": (Variation(actuator_strength=0.2),
                  "worn motors and battery charge: gains and torque limits +-20 %"),
    "timing": (Variation(timing_jitter=0.05),
               "the toy's firmware runs its gait from a cheap oscillator and battery voltage: +-5 % per action"),
    "measurement_noise": (Variation(position_noise=0.05, heading_noise=0.08),
                          "an overhead tracker's or a camera's errors: 5 cm and 0.08 rad (about 4.6 deg) standard "
                          "deviation, which the hand-coded behaviour must survive (>= 9/10)"),
    "camera_noise": (Variation(position_noise=0.02, heading_noise=0.03),
                     "a head camera's residual calibration and attitude error on top of its pixel quantisation: "
                     "2 cm and 0.03 rad (about 1.7 deg)"),
    "realistic": (Variation(friction=0.3, ball_mass=0.3, ball_damping=0.5, actuator_strength=0.2, timing_jitter=0.05,
                            position_noise=0.02, heading_noise=0.03),
                  "all of the gaps above at once, with camera-sized measurement noise"),
}


def load_variation(name_or_path: str | Path) -> Variation:
    """A preset by name (`PRESETS`), or a JSON file holding an object of Variation fields.

    Raises ValueError with one line naming the preset or the file, the field, and what was expected.
    """
    text = str(name_or_path)
    if text in PRESETS:
        return PRESETS[text][0]
    path = Path(text)
    if path.is_dir():
        raise ValueError(f"variation {text!r} is a folder, not a variation file; expected one of {sorted(PRESETS)} or "
                         "a JSON file")
    if path.suffix.lower() != ".json" and not path.is_file():
        raise ValueError(f"unknown variation preset {text!r}; expected one of {sorted(PRESETS)} or a JSON file")
    if not path.is_file():
        raise ValueError(f"variation file not found: {path}")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:  # ValueError: not UTF-8, not JSON, or an int of over 4300 digits
        raise ValueError(f"variation file {path}: not readable JSON ({str(e).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ValueError(f"variation file {path}: expected a JSON object of Variation fields, got "
                         f"{type(data).__name__}")
    base = Variation()
    if "preset" in data:
        preset = data.pop("preset")
        if not isinstance(preset, str):  # a list or an object names nothing (and is no key to look up)
            raise ValueError(f"variation file {path}: field 'preset': expected a preset name, one of {sorted(PRESETS)}, "
                             f"got {preset!r}")
        if preset not in PRESETS:
            raise ValueError(f"variation file {path}: field 'preset': unknown preset {preset!r}; expected one of "
                             f"{sorted(PRESETS)}")
        base = PRESETS[preset][0]
    try:
        return Variation.coerce(dataclasses.asdict(base) | data)
    except ValueError as e:
        raise ValueError(f"variation file {path}: {e}") from None
