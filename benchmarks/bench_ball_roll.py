"""How far the ball rolls: the shipped ball against the same ball with only its linear dofs damped.

    .venv/bin/python benchmarks/bench_ball_roll.py [--speed 0.8]

The ball is set rolling (the matching spin) along +x on the carpet, 1 m beside the robot, and stepped with mj_step.
Prints, for each ball, the distance rolled, when its speed has fallen to 1/e and when it is below 1 mm/s, and the
shipped ball's distance as a ratio of the other's. The free joint's damping (`tasks.field.FieldParams.ball_damping`)
acts on all six dofs alike; on the rotational ones it, not the rolling friction, is what stops the shipped ball
(models/field/README.md). Deterministic: no timing, so the machine's load does not move the figures.
"""

from __future__ import annotations

import mujoco
import numpy as np

from robosapien_io.args import Parser
from tasks.soccer import get_model_and_assets

STOPPED = 1e-3  # m/s


def roll(speed: float, damp_rotation: bool, seconds: float = 6.0) -> dict[str, float]:
    model = mujoco.MjModel.from_xml_string(*get_model_and_assets())
    data = mujoco.MjData(model)
    joint = model.joint("ball_root")
    dof = int(joint.dofadr[0])
    if not damp_rotation:
        model.dof_damping[dof + 3 : dof + 6] = 0.0
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    radius = model.geom("ball").size[0]
    data.joint("ball_root").qpos[:3] = (0.0, 1.0, radius)
    for _ in range(50):  # settle on the carpet
        mujoco.mj_step(model, data)
    data.qvel[dof : dof + 6] = (speed, 0.0, 0.0, 0.0, speed / radius, 0.0)  # rolling along +x
    x0 = float(data.joint("ball_root").qpos[0])
    n = int(seconds / model.opt.timestep)
    v = np.empty(n)
    for i in range(n):
        mujoco.mj_step(model, data)
        v[i] = data.qvel[dof]
    t = model.opt.timestep * np.arange(1, n + 1)
    return {"rolled_m": float(data.joint("ball_root").qpos[0]) - x0,
            "one_over_e_s": float(t[np.argmax(v < speed / np.e)]),
            "stopped_s": float(t[np.argmax(v < STOPPED)]) if np.any(v < STOPPED) else float("inf")}


def main(argv: list[str] | None = None) -> int:
    parser = Parser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--speed", type=float, default=0.8, help="initial rolling speed (m/s)")
    args = parser.parse_args(argv)
    if not 0.0 < args.speed <= 5.0:
        parser.error(f"--speed: expected a speed in (0, 5] m/s, got {args.speed}")
    shipped, linear = roll(args.speed, True), roll(args.speed, False)
    for label, r in (("shipped (all six dofs damped)", shipped), ("only the linear dofs damped", linear)):
        print(f"{label:32s}: rolled {100 * r['rolled_m']:6.1f} cm, speed 1/e at {r['one_over_e_s']:.3f} s, "
              f"below 1 mm/s at {r['stopped_s']:.2f} s")
    print(f"{'shipped / linear-only distance':32s}: {shipped['rolled_m'] / linear['rolled_m']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
