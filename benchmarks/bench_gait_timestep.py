"""Timestep convergence of the gait primitives, and raw simulation speed of the RoboSapien model.

    .venv/bin/python benchmarks/bench_gait_timestep.py [--n 50] [--seed 0] [--dt 0.005]

Convergence: every primitive's mean (Δx, Δy, Δyaw) from `tasks.calibrate.measure_primitives` at dt and dt/2 (same
seeded starts). The relative change of a component is |mean(dt) - mean(dt/2)| divided by
- its own |mean(dt/2)| for the primitive's main component (Δx of the walks, Δyaw of the turns);
- max(|mean(dt/2)|, S) for the others, where S is the smallest main displacement in that unit (the smaller walk |Δx| for
  Δx and Δy, the smaller turn |Δyaw| for Δyaw), so that near-zero drifts are judged against a real displacement.
PASS when every relative change is below 10%. As information, the same for the ball pushed by walk_forward.

Speed: steps/s of a Python mj_step loop feeding the gait (the baseline), of mj_step(nstep=...) in C, and of
mujoco.rollout with 1 and 2 threads, with the ratio of each against the baseline measured in this run.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from robosapien_io.args import ENV_SEED, Parser, int_at_least, number_in, positive_number
from tasks import calibrate
from tasks.gait import ACTION_NAMES, macro_ctrl

THRESHOLD = 0.10
MAIN = {"walk_forward": 0, "walk_backward": 0, "turn_right": 2, "turn_left": 2}


def relative_changes(coarse: dict, fine: dict) -> dict[str, np.ndarray]:
    """Relative change of each primitive's (Δx, Δy, Δyaw) means between two measure_primitives results."""
    mean = {k: np.array(fine["primitives"][k]["mean"]) for k in ACTION_NAMES}
    s_trans = min(abs(mean["walk_forward"][0]), abs(mean["walk_backward"][0]))
    s_rot = min(abs(mean["turn_right"][2]), abs(mean["turn_left"][2]))
    floor = np.array([s_trans, s_trans, s_rot])
    out = {}
    for name in ACTION_NAMES:
        diff = np.abs(np.array(coarse["primitives"][name]["mean"]) - mean[name])
        scale = np.maximum(np.abs(mean[name]), floor)
        scale[MAIN[name]] = abs(mean[name][MAIN[name]])
        out[name] = diff / scale
    return out


def ball_push(timestep: float, n: int = 24, seed: int = 0) -> float:
    """Mean forward displacement (cm) of the shipped ball (models/scene.xml: the soccer scene, its ball as
    tasks.field.FieldParams declares it, damping included) placed 9-15 cm ahead of the trunk during walk_forward."""
    model = mujoco.MjModel.from_xml_path(str(calibrate.model_path("scene.xml")))
    model.opt.timestep = timestep
    data = mujoco.MjData(model)
    adr = model.jnt_qposadr[model.joint("ball_root").id]
    radius = float(model.geom("ball").size[0])
    rng = np.random.default_rng(seed)
    ctrl = macro_ctrl(model, 0)
    pushes = []
    for _ in range(n):
        bx, by = rng.uniform(0.09, 0.15), rng.uniform(-0.04, 0.04)
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        data.qpos[adr : adr + 3] = (bx, by, radius)
        for row in ctrl:
            data.ctrl[:] = row
            mujoco.mj_step(model, data)
        pushes.append(data.qpos[adr] - bx)
    return 100.0 * float(np.mean(pushes))


def speed(timestep: float, seconds: float = 20.0) -> dict[str, float]:
    """Steps/s of the robot scene walking, by four ways of stepping it."""
    model = calibrate.load_model(timestep)
    data = mujoco.MjData(model)
    ctrl = np.concatenate([macro_ctrl(model, a) for a in range(4)])
    n_macro = max(1, round(seconds / (ctrl.shape[0] * timestep)))
    n_steps = n_macro * ctrl.shape[0]
    out = {}

    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    t0 = time.perf_counter()
    for _ in range(n_macro):
        for row in ctrl:
            data.ctrl[:] = row
            mujoco.mj_step(model, data)
    out["python mj_step loop (baseline)"] = n_steps / (time.perf_counter() - t0)

    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.ctrl[:] = ctrl[100]  # a row inside walk_forward (a macro action is 180 rows at the longest --dt)
    t0 = time.perf_counter()
    mujoco.mj_step(model, data, nstep=n_steps)
    out["mj_step(nstep) in C, fixed ctrl"] = n_steps / (time.perf_counter() - t0)

    state = calibrate.home_state(model, data)
    for threads in (1, 2):
        datas = [mujoco.MjData(model) for _ in range(threads)]
        nbatch = max(8, 2 * n_macro)
        batch = np.tile(state, (nbatch, 1))
        ctrls = np.tile(ctrl[None], (nbatch, 1, 1))
        t0 = time.perf_counter()
        calibrate.run_macros(model, datas, batch, ctrls)
        out[f"rollout, {threads} thread(s), batch of {nbatch}"] = batch.shape[0] * ctrl.shape[0] / (time.perf_counter() - t0)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = Parser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int_at_least(1), default=50, help="trials per primitive at each timestep")
    parser.add_argument("--seed", type=ENV_SEED, default=0)
    # dt/2 is run too, so dt is at least twice the smallest timestep the model takes
    parser.add_argument("--dt", type=number_in(2 * calibrate.MIN_TIMESTEP, calibrate.MAX_TIMESTEP), default=None,
                        help=f"timestep to test (s, {2 * calibrate.MIN_TIMESTEP:g} to {calibrate.MAX_TIMESTEP:g}; default: the "
                             "model's)")
    parser.add_argument("--speed-seconds", type=positive_number, default=20.0, help="simulated seconds per speed figure")
    args = parser.parse_args(argv)
    dt = args.dt if args.dt is not None else float(calibrate.load_model().opt.timestep)

    t0 = time.perf_counter()
    coarse = calibrate.measure_primitives(args.n, args.seed, dt)
    fine = calibrate.measure_primitives(args.n, args.seed, dt / 2)
    wall = time.perf_counter() - t0
    rel = relative_changes(coarse, fine)
    print(f"Timestep convergence: dt = {dt * 1000:g} ms vs dt/2 = {dt * 500:g} ms, n = {args.n} per primitive ({wall:.1f} s)")
    print(f"{'primitive':<14} {'mean at dt (cm, cm, deg)':<28} {'mean at dt/2':<28} relative change (dx, dy, dyaw)")
    ok = True
    for name in ACTION_NAMES:
        a, b = coarse["primitives"][name]["mean"], fine["primitives"][name]["mean"]
        passed = bool(np.all(rel[name] < THRESHOLD))
        ok &= passed
        print(
            f"{name:<14} {a[0]:+6.2f} {a[1]:+6.2f} {a[2]:+7.2f}        {b[0]:+6.2f} {b[1]:+6.2f} {b[2]:+7.2f}        "
            + "  ".join(f"{100 * r:5.1f}%" for r in rel[name])
            + ("  PASS" if passed else "  FAIL")
        )
    print(f"falls: {coarse['falls']} at dt, {fine['falls']} at dt/2")
    worst = max(ACTION_NAMES, key=lambda name: float(np.max(rel[name])))
    print(f"largest change of a primitive's mean displacement: {100 * float(np.max(rel[worst])):.1f}% ({worst})")
    print(f"convergence overall: {'PASS' if ok else 'FAIL'} (threshold {100 * THRESHOLD:.0f}%)")

    push_dt, push_half = ball_push(dt), ball_push(dt / 2)
    print(
        f"ball pushed by walk_forward (info): {push_dt:.1f} cm at dt, {push_half:.1f} cm at dt/2, "
        f"change {100 * abs(push_dt - push_half) / abs(push_half):.1f}%"
    )

    print(f"\nSpeed at dt = {dt * 1000:g} ms (robot scene, walking):")
    figures = speed(dt, args.speed_seconds)
    base = next(iter(figures.values()))
    for label, steps in figures.items():
        print(f"  {label:<40} {steps:>10,.0f} steps/s  x{steps / base:4.2f}  ({steps * dt:,.0f}x real time)")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
