"""Simulation speed: env.step against the raw physics of its macro actions, and 2 cores against one.

    python benchmarks/bench_sim.py [--actions 200] [--scenes-only] [--stages]
    valgrind --tool=callgrind --toggle-collect=mj_step python benchmarks/bench_sim.py --steps-only scene --actions 40

Prints, from one run (the machine is shared and noisy, so only same-run ratios mean much):
- macro actions/s of the robot alone (`models/robosapien/scene.xml`), the soccer scene, and a frozen copy of the scene
  as of 2026-12-16 (`benchmarks/reference/`), each run natively as env.step does (one rollout per macro action, the
  sensor stage skipped), with the ratios scene/robot (target >= 0.85) and scene/reference; the reference copy also as
  env.step ran it on 2026-12-16 (sensors in every step), the baseline for "faster than then"; then the profile: the
  same for variants of the scene that take one part away (the ball's contacts, the ball's dofs, the goals, the field
  lines), which says where the gap to the robot alone goes. CPU time, best of interleaved repetitions, against the
  load of other processes;
- with --stages, MuJoCo's own timers (`mjData.timer`, microseconds per physics step by pipeline stage, least of
  interleaved repetitions) for the robot alone, the scene and the reference, with the mean contact count, constraint
  rows and solver iterations (summed over the constraint islands) per step: which stage the scene makes grow;
- with --steps-only MODEL, nothing but the same macro actions stepped with `mj_step` (no timing, no output but the
  final trunk position), so that callgrind counts the instructions of the physics alone: a measure the machine's load
  does not move, where timings on a shared machine scatter by a few per cent;
- raw physics steps/s: the macro actions env.step runs, replayed from their start states as native rollouts with
  the sensors skipped, as env.step runs them, but without the task, trajectory and observation;
- `env.step` physics steps/s and macro actions/s, and their ratio to raw (target >= 0.9: the env's own overhead at
  most 10 %); each the best of three interleaved runs;
- `mujoco.rollout` over a batch of worlds with 2 threads against 1 thread;
- the batched vector env (`tasks.batch.SoccerVectorEnv`, one rollout over 8 worlds) with 1 and 2 threads, and
  gymnasium's AsyncVectorEnv over 2 processes, against one env, in macro actions/s (target >= 1.7x with 2 threads).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np

import tasks
from robosapien_io.args import Parser
from tasks import gait
from tasks.gym_env import SoccerEnv, make_vector_env
from tasks.physics import sensors_skipped

_ROOT = Path(__file__).resolve().parent.parent
ROBOT_SCENE = _ROOT / "models" / "robosapien" / "scene.xml"
REFERENCE_SCENE = Path(__file__).resolve().parent / "reference" / "scene-2026-12-16.xml"


def _without_ball_contacts(spec: mujoco.MjSpec) -> None:
    spec.geom("ball").contype = spec.geom("ball").conaffinity = 0


def _ball_frozen(spec: mujoco.MjSpec) -> None:
    spec.delete(spec.joint("ball_root"))


def _without_goals(spec: mujoco.MjSpec) -> None:
    for body in ("opponent_goal", "own_goal"):
        spec.delete(spec.body(body))


def _without_lines(spec: mujoco.MjSpec) -> None:
    for geom in list(spec.geoms):
        if geom.name.startswith(("line_", "centre_")):
            spec.delete(geom)


# What each profile variant takes away from the soccer scene (timing only: these are not models to simulate with).
PROFILE_VARIANTS: dict[str, Callable[[mujoco.MjSpec], None]] = {
    "no ball contacts": _without_ball_contacts,
    "ball frozen (no dofs)": _ball_frozen,
    "no goals": _without_goals,
    "no field lines": _without_lines,
}


def _macro_runner(model: mujoco.MjModel, n_actions: int, skip_sensors: bool = True) -> Callable[[], float]:
    """A closure timing `n_actions` macro actions run as env.step runs them: one native rollout each, chained.

    `skip_sensors=False` runs them as env.step did until 2026-12-16, with the sensor stage in every physics step.
    """
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, data, start, full)
    ctrls = [gait.macro_ctrl(model, a)[None] for a in range(4)]
    acts = _actions(n_actions)

    def run() -> float:
        # One MjData and no thread pool: the rollout runs on this thread, so CPU time is this model's alone.
        state = start.copy()
        t0 = time.process_time()
        with sensors_skipped([model] if skip_sensors else []):  # as `MacroRunner` runs a macro action
            for a in acts:
                states, _ = mujoco.rollout.rollout(model, data, state, ctrls[a])
                state = states[0, -1]
        return n_actions / (time.process_time() - t0)

    return run


_AS_BEFORE = "reference, sensors every step"  # the scene as env.step stepped it on 2026-12-16


def scene_rates(n_actions: int, reps: int = 9) -> dict[str, float]:
    """Macro actions/s (best of `reps`, CPU time) of the robot alone, the scene, its reference copy and the profile."""
    scene = _ROOT / "models" / "scene.xml"
    models = {"robot alone": mujoco.MjModel.from_xml_path(str(ROBOT_SCENE)),
              "soccer scene": mujoco.MjModel.from_xml_path(str(scene)),
              "reference scene (2026-12-16)": mujoco.MjModel.from_xml_path(str(REFERENCE_SCENE))}
    for name, edit in PROFILE_VARIANTS.items():
        spec = mujoco.MjSpec.from_file(str(scene))
        edit(spec)
        models[f"scene, {name}"] = spec.compile()
    runners = {name: _macro_runner(m, n_actions) for name, m in models.items()}
    runners[_AS_BEFORE] = _macro_runner(models["reference scene (2026-12-16)"], n_actions, skip_sensors=False)
    best = dict.fromkeys(runners, 0.0)
    for _ in range(reps):  # interleaved, so drift in the machine's load hits every model alike
        for name, run in runners.items():
            best[name] = max(best[name], run())
    return best


def print_scene_rates(n_actions: int) -> None:
    rates = scene_rates(n_actions)
    robot, scene, ref = rates["robot alone"], rates["soccer scene"], rates["reference scene (2026-12-16)"]
    for name, r in rates.items():
        print(f"{name:38s}: {r:7.1f} macro actions/s   x{r / robot:.3f} of the robot alone")
    print(f"{'ratio scene / robot alone':38s}: {scene / robot:7.3f}   (target >= 0.85)")
    print(f"{'ratio scene / reference scene':38s}: {scene / ref:7.3f}")
    print(f"{'ratio scene / reference as then':38s}: {scene / rates[_AS_BEFORE]:7.3f}")


# The models the scene is compared with, by the name --steps-only takes.
def _compared_models() -> dict[str, Path]:
    return {"robot": ROBOT_SCENE, "scene": _ROOT / "models" / "scene.xml", "reference": REFERENCE_SCENE}


_STAGES = ("STEP", "POSITION", "POS_KINEMATICS", "POS_INERTIA", "POS_COLLISION", "COL_BROAD", "COL_NARROW", "POS_MAKE",
           "POS_PROJECT", "VELOCITY", "ACTUATION", "CONSTRAINT", "ADVANCE")


class _StageProfile:
    """Per-stage microseconds per step (MuJoCo's timers) and the solver's per-step load over a fixed gait."""

    def __init__(self, model: mujoco.MjModel, n_actions: int) -> None:
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR  # as `MacroRunner` runs a macro action
        self.model, self.data = model, mujoco.MjData(model)
        self.ctrls = [gait.macro_ctrl(model, a) for a in range(4)]
        self.acts = _actions(n_actions)
        self.us = np.full(len(_STAGES), np.inf)
        self.load: dict[str, float] = {}

    def run(self) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, 0)  # also zeroes the timers
        counts = np.zeros(4)  # contacts, constraint rows, solver iterations, islands
        first = not self.load
        for a in self.acts:
            for row in self.ctrls[a]:
                d.ctrl[:] = row
                mujoco.mj_step(m, d)
                if first:  # the same deterministic trajectory every repetition: count it once
                    counts += d.ncon, d.nefc, d.solver_niter[:max(d.nisland, 1)].sum(), d.nisland
        n = len(self.acts) * len(self.ctrls[0])
        if first:
            self.load = dict(zip(("contacts", "constraint rows", "solver iterations", "islands"), counts / n, strict=True))
        # Timers are wall-clock: the least of interleaved repetitions is the one the other processes disturbed least.
        us = [1e6 * d.timer[getattr(mujoco.mjtTimer, f"mjTIMER_{s}")].duration / n for s in _STAGES]
        self.us = np.minimum(self.us, us)


def print_stage_profile(n_actions: int, reps: int = 7) -> None:
    profiles = {name: _StageProfile(mujoco.MjModel.from_xml_path(str(path)), n_actions)
                for name, path in _compared_models().items()}
    for _ in range(reps):
        for prof in profiles.values():
            prof.run()
    print(f"{'per physics step':24s}" + "".join(f"{name:>12s}" for name in profiles))
    for key in next(iter(profiles.values())).load:
        print(f"{key:24s}" + "".join(f"{p.load[key]:12.2f}" for p in profiles.values()))
    for i, stage in enumerate(_STAGES):
        print(f"{stage.lower() + ' (us)':24s}" + "".join(f"{p.us[i]:12.3f}" for p in profiles.values()))


def steps_only(name: str, n_actions: int) -> None:
    model = mujoco.MjModel.from_xml_path(str(_compared_models()[name]))
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR  # as `MacroRunner` runs a macro action
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    ctrls = [gait.macro_ctrl(model, a) for a in range(4)]
    for a in _actions(n_actions):
        for row in ctrls[a]:
            data.ctrl[:] = row
            mujoco.mj_step(model, data)
    print(f"{name}: trunk at {np.round(data.qpos[:3], 4)} after {n_actions} macro actions")


def _actions(n: int, seed: int = 0) -> np.ndarray:
    # Forward-heavy, like the behaviour; the episode restarts whenever it ends.
    return np.random.default_rng(seed).choice(4, size=n, p=[0.55, 0.1, 0.175, 0.175])


def macro_starts(n_actions: int) -> tuple[mujoco.MjModel, list[tuple[np.ndarray, np.ndarray, int]]]:
    """The start state, warm start and action of each macro action `env_step` runs (untimed), to replay them raw."""
    env = tasks.load("training", seed=0)
    env.reset()
    model, data = env.physics.model.ptr, env.physics.data.ptr
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    starts = []
    for a in _actions(n_actions):
        state = np.empty(mujoco.mj_stateSize(model, full))
        mujoco.mj_getState(model, data, state, full)
        starts.append((state, data.qacc_warmstart.copy(), int(a)))
        if env.step(int(a)).last():
            env.reset()
    return model, starts


def raw_rollout(model: mujoco.MjModel, starts: list[tuple[np.ndarray, np.ndarray, int]]) -> float:
    """The physics alone of the macro actions env.step runs: each replayed from its start state as one native rollout
    with the sensors skipped, as env.step runs it, but without the task, trajectory and observation. The baseline of
    env.step's own overhead: the same physics, the same episodes (resets included)."""
    ctrls = [gait.macro_ctrl(model, a) for a in range(4)]
    scratch = mujoco.MjData(model)
    out = {len(c): np.empty((1, len(c), starts[0][0].size)) for c in ctrls}
    steps = 0
    with sensors_skipped([model]):
        start = time.perf_counter()
        for state, warm, a in starts:
            ctrl = ctrls[a]
            mujoco.rollout.rollout(model, scratch, state, ctrl[None], state=out[len(ctrl)], initial_warmstart=warm[None])
            steps += len(ctrl)
        elapsed = time.perf_counter() - start
    return steps / elapsed


def env_step(n_actions: int) -> tuple[float, float]:
    env = tasks.load("training", seed=0)
    env.reset()
    steps_per_action = round(gait.MACRO_DURATION / env.physics.timestep())
    start = time.perf_counter()
    for a in _actions(n_actions):
        if env.step(int(a)).last():
            env.reset()
    elapsed = time.perf_counter() - start
    return n_actions * steps_per_action / elapsed, n_actions / elapsed


def rollout_batch(nthread: int, nworld: int = 8, reps: int = 3) -> float:
    env = tasks.load("training", seed=0)
    env.reset()
    model = env.physics.model.ptr
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, env.physics.data.ptr, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = np.stack([gait.macro_ctrl(model, int(a)) for a in _actions(nworld)])
    start = time.perf_counter()
    with mujoco.rollout.Rollout(nthread=nthread) as r:
        for _ in range(reps):
            r.rollout(model, datas, np.tile(state, (nworld, 1)), ctrl)
    return reps * ctrl.shape[0] * ctrl.shape[1] / (time.perf_counter() - start)


def vector_env(n_actions: int, num_envs: int, backend: str = "rollout", nthread: int = 2) -> float:
    venv = make_vector_env("training", num_envs=num_envs, backend=backend, nthread=nthread)
    venv.reset(seed=list(range(num_envs)))
    acts = _actions(n_actions * num_envs).reshape(n_actions, num_envs)
    start = time.perf_counter()
    for a in acts:
        venv.step(a)  # autoreset restarts finished worlds
    elapsed = time.perf_counter() - start
    venv.close()
    return n_actions * num_envs / elapsed


def single_env(n_actions: int) -> float:
    env = SoccerEnv("training")
    env.reset(seed=0)
    start = time.perf_counter()
    for a in _actions(n_actions):
        *_, term, trunc, _ = env.step(int(a))
        if term or trunc:
            env.reset()
    return n_actions / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> None:
    parser = Parser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--actions", type=int, default=200, help="macro actions per measurement")
    parser.add_argument("--scenes-only", action="store_true", help="only the robot / scene / reference comparison")
    parser.add_argument("--stages", action="store_true", help="also MuJoCo's per-stage timers for the three models")
    parser.add_argument("--steps-only", choices=sorted(_compared_models()),
                        help="only step this model through --actions macro actions (for callgrind)")
    args = parser.parse_args(argv)
    if args.steps_only:
        if args.actions < 1:
            parser.error(f"--actions: expected at least 1, got {args.actions}")
        steps_only(args.steps_only, args.actions)
        return
    if args.actions < 16:
        parser.error(f"--actions: expected at least 16, got {args.actions}")
    n = args.actions
    print_scene_rates(max(4, n // 20))
    if args.stages:
        print_stage_profile(max(4, n // 20))
    if args.scenes_only:
        return
    model = tasks.load("training").physics.model
    print(f"model: nq={model.nq} nv={model.nv} nu={model.nu} timestep={model.opt.timestep * 1e3:.1f} ms, "
          f"{round(gait.MACRO_DURATION / model.opt.timestep)} physics steps per macro action")
    raw = env_sps = env_aps = 0.0
    replay = macro_starts(n)
    for _ in range(3):  # the best of three interleaved runs each: one pass scatters by 10-20 % on a shared machine
        raw = max(raw, raw_rollout(*replay))
        sps, aps = env_step(n)
        env_sps, env_aps = max(env_sps, sps), max(env_aps, aps)
    print(f"raw rollout (physics)  : {raw:10.0f} physics steps/s")
    print(f"env.step (rollout)     : {env_sps:10.0f} physics steps/s = {env_aps:6.1f} macro actions/s "
          f"({env_aps * gait.MACRO_DURATION:.0f}x real time)")
    print(f"ratio env/raw          : {env_sps / raw:10.2f}   (target >= 0.9)")
    r1, r2 = rollout_batch(1), rollout_batch(2)
    print(f"rollout batch 1 thread : {r1:10.0f} physics steps/s")
    print(f"rollout batch 2 threads: {r2:10.0f} physics steps/s   ratio {r2 / r1:.2f}")
    one = single_env(n // 2)
    # Eight worlds keep both threads busy: with fewer, the slowest world of each step leaves a thread idle.
    b1 = vector_env(n // 8, 8, nthread=1)
    b2 = vector_env(n // 8, 8, nthread=2)
    asy = vector_env(n // 4, 2, backend="async")
    one = 0.5 * (one + single_env(n // 2))  # before and after, against drift in the machine's load
    print(f"gym env, 1 process     : {one:10.1f} macro actions/s")
    print(f"SoccerVectorEnv 8 worlds, 1 thread : {b1:6.1f} macro actions/s   ratio {b1 / one:.2f}")
    print(f"SoccerVectorEnv 8 worlds, 2 threads: {b2:6.1f} macro actions/s   ratio {b2 / one:.2f}   (target >= 1.7)")
    print(f"AsyncVectorEnv 2 processes         : {asy:6.1f} macro actions/s   ratio {asy / one:.2f}")


if __name__ == "__main__":
    main()
