"""Each primitive's displacement under the physics the variation box allows (friction, actuator strength), against
the nominal model in the same run.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_primitives_variation.py

One macro action of each primitive, after one other action (a walk_backward before walk_forward, a walk_forward
before the others), from the soccer scene's start with the ball far away; the factors are applied as
`tasks.variation.PhysicsScaler` applies a drawn variation. Printed per case: the step along the primitive's main
component (walk dx in cm, turn dyaw in degrees) and its ratio to the nominal step. It backs the figures of
models/robosapien/README.md (friction x0.7 and x1.3) and of `tasks.variation.MAX_SPREAD` (the box's corners).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from robosapien_io.args import Parser
from tasks.gait import ACTION_NAMES, macro_ctrl
from tasks.soccer import load_physics
from tasks.variation import PhysicsScaler

# (friction, actuator strength) factors; the last four are the corners of the box's friction x actuator face.
CASES = {"nominal": (1.0, 1.0), "friction x0.7": (0.7, 1.0), "friction x1.3": (1.3, 1.0),
         "friction x0.5": (0.5, 1.0), "friction x1.5": (1.5, 1.0), "actuators x0.5": (1.0, 0.5),
         "actuators x1.5": (1.0, 1.5), "friction x0.5, actuators x0.5": (0.5, 0.5),
         "friction x0.5, actuators x1.5": (0.5, 1.5), "friction x1.5, actuators x0.5": (1.5, 0.5),
         "friction x1.5, actuators x1.5": (1.5, 1.5)}
WALK_FORWARD, WALK_BACKWARD = 0, 1


def steps(physics, scaler: PhysicsScaler, friction: float, actuators: float) -> list[float]:
    """The main component of each primitive's step: dx (cm) for the walks, dyaw (deg) for the turns."""
    m, d = physics.model.ptr, physics.data.ptr
    scaler.apply_scales(m, d, {"friction": friction, "ball_mass": 1.0, "ball_damping": 1.0,
                               "actuator_strength": actuators})
    out = []
    for action in range(len(ACTION_NAMES)):
        mujoco.mj_resetData(m, d)
        physics.place_robot(0.0, 0.0, 0.0)
        physics.place_ball(-1.5, 1.0)  # out of every primitive's way
        mujoco.mj_forward(m, d)
        for before in (WALK_BACKWARD if action == WALK_FORWARD else WALK_FORWARD, action):
            x0, y0, h0 = physics.robot_pose()
            for row in macro_ctrl(m, before):
                d.ctrl[:] = row
                mujoco.mj_step(m, d)
        x, y, h = physics.robot_pose()
        if action in (WALK_FORWARD, WALK_BACKWARD):
            out.append(100.0 * (math.cos(h0) * (x - x0) + math.sin(h0) * (y - y0)))
        else:
            out.append(math.degrees(math.remainder(h - h0, 2 * math.pi)))
    return out


def main(argv: list[str] | None = None) -> int:
    Parser(description=__doc__.split("\n\n")[0]).parse_args(argv)
    physics = load_physics()
    scaler = PhysicsScaler(physics.model.ptr)
    rows = {name: steps(physics, scaler, *factors) for name, factors in CASES.items()}
    nominal = np.array(rows["nominal"])
    print(f"{'case':<32}" + "".join(f"{n:>22}" for n in ACTION_NAMES))
    unit = ("cm", "cm", "deg", "deg")
    for name, values in rows.items():
        cells = [f"{v:+6.1f} {u:<3} ({v / n:4.2f}x)" for v, u, n in zip(values, unit, nominal, strict=True)]
        print(f"{name:<32}" + "".join(f"{c:>22}" for c in cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
