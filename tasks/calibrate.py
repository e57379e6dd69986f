"""Measure the four gait primitives from randomised starts and optionally write the table into the robot README.

    python -m tasks.calibrate [--n 100] [--seed 0] [--sequence 1000] [--write-readme]

Each primitive runs n times. A trial starts from the home pose with a random heading and a small random joint
perturbation, then runs one random *previous* action (random timing jitter) and measures the primitive from wherever
that left the robot, so the table also shows that the 0.4 s pause makes actions independent of history. Displacements
are in the robot's egocentric frame at the start of the measured action (x forward, y left); yaw is positive
counter-clockwise seen from above. A fall is a trunk tilt of more than 45 deg from upright at any physics step.
"""

from __future__ import annotations

import datetime as _dt
import sys
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from robosapien_io import atomic
from robosapien_io.args import ENV_SEED, Parser, int_at_least, number_in, run_script
from tasks.assets import model_path
from tasks.gait import ACTION_NAMES, MACRO_DURATION, GaitParams, macro_ctrl
from tasks.physics import sensors_skipped
from tasks.state import pose_displacement

FALL_TILT_DEG = 45.0
TABLE_BEGIN = "<!-- primitive-table:begin -->"
TABLE_END = "<!-- primitive-table:end -->"
_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
_JOINT_NOISE = 0.02  # rad, uniform, on every actuated joint of the start pose
_TIME_SCALE_JITTER = (0.95, 1.05)
# The timesteps the command lines take (s): from 0.1 ms (36,000 control rows a macro action, 50 x finer than the
# model's 5 ms) to 20 ms, the coarsest at which the gait still walks and turns (2026-12-18, `--n 3`: walk_forward
# 16.3 cm and the turns 45 degrees against 12.6 cm and 32 at 5 ms). Coarser, the contacts are not resolved and the
# table printed physics that had diverged: at 30 ms a turn came out 58 degrees, at 50 ms the robot fell, at 70 ms a
# turn moved it 291 m, and from 0.1 s MuJoCo's own reset of the diverged state read as displacements of 0.
MIN_TIMESTEP, MAX_TIMESTEP = 1e-4, 0.02
TIMESTEP = number_in(MIN_TIMESTEP, MAX_TIMESTEP)  # this one's --timestep, bench_gait_timestep's --dt


def load_model(timestep: float | None = None) -> mujoco.MjModel:
    """The robot alone on a flat floor (models/robosapien/scene.xml), optionally with another timestep."""
    model = mujoco.MjModel.from_xml_path(str(model_path("robosapien", "scene.xml")))
    if timestep is not None:
        if not MIN_TIMESTEP <= timestep <= MAX_TIMESTEP:  # nan fails too
            raise ValueError(f"timestep must be in [{MIN_TIMESTEP:g}, {MAX_TIMESTEP:g}] s, got {timestep!r}")
        model.opt.timestep = timestep
    return model


def yaw_of(quat: np.ndarray) -> np.ndarray:
    """Heading (rad) of wxyz quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(quat, -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def tilt_deg(quat: np.ndarray) -> np.ndarray:
    """Angle (deg) between the trunk's z axis and the world's z axis, for wxyz quaternions (..., 4)."""
    _, x, y, _ = np.moveaxis(quat, -1, 0)
    return np.degrees(np.arccos(np.clip(1 - 2 * (x * x + y * y), -1.0, 1.0)))


def _root_qpos_slice(model: mujoco.MjModel) -> slice:
    """Where the free joint `root` sits inside a FULLPHYSICS state vector (time comes first)."""
    adr = model.jnt_qposadr[model.joint("root").id]
    return slice(1 + adr, 1 + adr + 7)


def home_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """FULLPHYSICS state of the `home` keyframe."""
    mujoco.mj_resetDataKeyframe(model, data, model.keyframe("home").id)
    mujoco.mj_forward(model, data)
    state = np.empty(mujoco.mj_stateSize(model, _STATE_SPEC))
    mujoco.mj_getState(model, data, state, _STATE_SPEC)
    return state


def random_start_states(model: mujoco.MjModel, n: int, rng: np.random.Generator) -> np.ndarray:
    """n home states with a random heading and uniform ±0.02 rad noise on the actuated joints (soles stay parallel)."""
    data = mujoco.MjData(model)
    base = home_state(model, data)
    root = _root_qpos_slice(model)
    states = np.tile(base, (n, 1))
    heading = rng.uniform(-np.pi, np.pi, n)
    states[:, root.start + 3] = np.cos(heading / 2)
    states[:, root.start + 6] = np.sin(heading / 2)
    for i in range(model.nu):
        jid = model.actuator_trnid[i, 0]
        states[:, 1 + model.jnt_qposadr[jid]] += rng.uniform(-_JOINT_NOISE, _JOINT_NOISE, n)
    for side in "lr":  # the sole-parallel linkage: ankle pitch = -hip pitch
        hip = 1 + model.jnt_qposadr[model.joint(f"{side}_hip_pitch").id]
        ankle = 1 + model.jnt_qposadr[model.joint(f"{side}_ankle_pitch").id]
        states[:, ankle] = -states[:, hip]
    return states


def run_macros(
    model: mujoco.MjModel, datas: list[mujoco.MjData], states: np.ndarray, ctrls: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Roll out one macro action per row; returns (final states (b, nstate), max trunk tilt in deg (b,))."""
    with sensors_skipped([model]):  # only the states are read
        traj, _ = rollout.rollout(model, datas, states, ctrls)
    root = _root_qpos_slice(model)
    quats = traj[:, :, root.start + 3 : root.stop]
    return traj[:, -1].copy(), tilt_deg(quats).max(axis=1)


def displacement(model: mujoco.MjModel, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """(b, 3): Δx, Δy (m) in the egocentric frame of `before`, and Δyaw (deg, wrapped), from state rows."""
    root = _root_qpos_slice(model)

    def pose(rows: np.ndarray) -> np.ndarray:
        return np.column_stack([rows[:, root.start : root.start + 2], yaw_of(rows[:, root.start + 3 : root.stop])])

    return pose_displacement(pose(before), pose(after))


# measure_primitives reports cm, cm, deg; a calibration file (tasks.hardware.calibrate) holds m, m, deg.
TO_CALIBRATION_UNITS = (0.01, 0.01, 1.0)


def measure_primitives(
    n: int = 100, seed: int = 0, timestep: float | None = None, *, params: GaitParams | None = None, threads: int = 2
) -> dict:
    """Run every primitive n times from randomised starts; mean/std of Δx, Δy (m), Δyaw (deg) and falls.

    Returns {"timestep", "n", "seed", "falls", "primitives": {name: {"mean": [dx, dy, dyaw], "std": [...],
    "falls": int, "samples": (n, 3) array}}}. Seeded: the same arguments give the same numbers.
    """
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"n must be a positive int, got {n!r}")
    params = params or GaitParams()
    model = load_model(timestep)
    rng = np.random.default_rng(seed)
    datas = [mujoco.MjData(model) for _ in range(max(1, threads))]
    na = len(ACTION_NAMES)
    measured = np.repeat(np.arange(na), n)
    previous = rng.integers(0, na, na * n)
    jitter = rng.uniform(*_TIME_SCALE_JITTER, na * n)
    starts = random_start_states(model, na * n, rng)

    prev_ctrl = np.stack(
        [macro_ctrl(model, int(a), params=params, time_scale=float(s)) for a, s in zip(previous, jitter, strict=True)]
    )
    before, prev_tilt = run_macros(model, datas, starts, prev_ctrl)
    ctrls = {a: macro_ctrl(model, a, params=params) for a in range(na)}
    after, tilt = run_macros(model, datas, before, np.stack([ctrls[int(a)] for a in measured]))
    disp = displacement(model, before, after)
    fell = np.maximum(prev_tilt, tilt) > FALL_TILT_DEG

    result: dict = {"timestep": float(model.opt.timestep), "n": n, "seed": seed, "falls": int(fell.sum()), "primitives": {}}
    for a, name in enumerate(ACTION_NAMES):
        rows = measured == a
        samples = disp[rows] * np.array([100.0, 100.0, 1.0])  # cm, cm, deg for readable tables
        result["primitives"][name] = {
            "mean": samples.mean(axis=0).tolist(),
            "std": samples.std(axis=0).tolist(),
            "falls": int(fell[rows].sum()),
            "samples": samples,
        }
    return result


def calibration_document(params: GaitParams | None = None, repeats: int = 5, seed: int = 0) -> dict:
    """The calibration file a robot walking `params` gives (`tasks.hardware.calibrate`'s schema, "measured_by":
    "simulation"): `repeats` samples of each primitive from randomised starts, as `imitq hardware calibrate` measures
    a real robot, without a tape measure's or a tracker's error. `tasks.hardware.calibrate.load_odometry` reads it."""
    from tasks.hardware.calibrate import build_calibration

    measured = measure_primitives(n=repeats, seed=seed, params=params)
    to_file = np.array(TO_CALIBRATION_UNITS)
    samples = {name: [dict(zip(("dx", "dy", "dyaw"), row.tolist(), strict=True)) for row in p["samples"] * to_file]
               for name, p in measured["primitives"].items()}
    return build_calibration(samples, robot="simulation", measured_by="simulation")


def random_sequence(n_actions: int, seed: int = 0, timestep: float | None = None, *, params: GaitParams | None = None) -> dict:
    """n_actions consecutive random actions (random timing jitter) from home; counts falls (the robot is not reset).

    Returns {"n_actions", "falls", "max_tilt_deg", "actions"}. After a fall the sequence stops.
    """
    params = params or GaitParams()
    model = load_model(timestep)
    rng = np.random.default_rng(seed)
    data = [mujoco.MjData(model)]
    state = home_state(model, data[0])[None]
    actions = rng.integers(0, len(ACTION_NAMES), n_actions)
    scales = rng.uniform(*_TIME_SCALE_JITTER, n_actions)
    max_tilt = 0.0
    for k, (a, s) in enumerate(zip(actions, scales, strict=True)):
        state, tilt = run_macros(model, data, state, macro_ctrl(model, int(a), params=params, time_scale=float(s))[None])
        max_tilt = max(max_tilt, float(tilt[0]))
        if tilt[0] > FALL_TILT_DEG:
            return {"n_actions": k + 1, "falls": 1, "max_tilt_deg": max_tilt, "actions": actions[: k + 1]}
    return {"n_actions": n_actions, "falls": 0, "max_tilt_deg": max_tilt, "actions": actions}


def format_table(result: dict, sequence: dict | None = None) -> str:
    """Markdown table of a measure_primitives result (cm, cm, deg)."""
    lines = [
        "| action | Δx mean (cm) | Δx std | Δy mean (cm) | Δy std | Δyaw mean (deg) | Δyaw std | falls |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for a, (name, p) in enumerate(result["primitives"].items()):
        (mx, my, mz), (sx, sy, sz) = p["mean"], p["std"]
        lines.append(
            f"| {a} {name} | {mx:+.1f} | {sx:.1f} | {my:+.1f} | {sy:.1f} | {mz:+.1f} | {sz:.1f} | {p['falls']}/{result['n']} |"
        )
    lines.append("")
    lines.append(
        f"n = {result['n']} per primitive, seed {result['seed']}, timestep {result['timestep'] * 1000:g} ms, "
        f"macro action {MACRO_DURATION} s."
    )
    if sequence is not None:
        lines.append(
            f"Random sequence: {sequence['falls']} falls in {sequence['n_actions']} consecutive random actions "
            f"(max trunk tilt {sequence['max_tilt_deg']:.1f} deg)."
        )
    return "\n".join(lines)


def write_readme_table(table: str, readme: Path | None = None) -> Path:
    """Replace the text between the primitive-table markers of the robot README, atomically."""
    readme = readme or model_path("robosapien", "README.md")
    text = readme.read_text()
    if TABLE_BEGIN not in text or TABLE_END not in text or text.index(TABLE_BEGIN) > text.index(TABLE_END):
        raise ValueError(f"{readme}: expected the markers {TABLE_BEGIN!r} then {TABLE_END!r}")
    head, rest = text.split(TABLE_BEGIN, 1)
    _, tail = rest.split(TABLE_END, 1)
    new = f"{head}{TABLE_BEGIN}\n{table}\n{TABLE_END}{tail}"
    return atomic.write_text(readme, new)


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m tasks.calibrate",
                    description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int_at_least(1), default=100, help="trials per primitive (default 100)")
    parser.add_argument("--seed", type=ENV_SEED, default=0)
    parser.add_argument("--sequence", type=int_at_least(0), default=1000,
                        help="consecutive random actions for the fall count")
    parser.add_argument("--timestep", type=TIMESTEP, default=None,
                        help=f"override the model's timestep (s, {MIN_TIMESTEP:g} to {MAX_TIMESTEP:g})")
    parser.add_argument("--write-readme", action="store_true", help="write the table into models/robosapien/README.md")
    args = parser.parse_args(argv)

    result = measure_primitives(args.n, args.seed, args.timestep)
    sequence = random_sequence(args.sequence, args.seed, args.timestep) if args.sequence else None
    table = format_table(result, sequence)
    print(table)
    if args.write_readme:
        stamp = f"Measured {_dt.date.today().isoformat()} on 2 cores, no GPU, with `python -m tasks.calibrate`."
        path = write_readme_table(f"{stamp}\n\n{table}")
        print(f"wrote {path}", file=sys.stderr)
    total = result["falls"] + (sequence["falls"] if sequence else 0)
    return 1 if total else 0


if __name__ == "__main__":
    raise SystemExit(run_script(main))
