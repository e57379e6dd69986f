"""Overhead of rerun recording on a training run: the same episodes with and without the recorder, in one process.

    python benchmarks/bench_rerun.py [--trials 10] [--actions 30] [--every 10] [--repeats 3] [--experiment]

Loop mode (default): trials of one training + one scoring episode on the real soccer envs, seeded random actions
(at most --actions per episode), driving the recorder through the same hook `imitq.experiment.run_experiment` calls.
Baseline and recorded passes alternate (--repeats times each) and the fastest of each is compared: other processes
only ever add time. The verdict uses CPU time (this process, rerun's writer threads included), which other processes
on a shared machine disturb far less than wall time; both are printed. Loop mode excludes the learner's own time, so
its ratio is an upper bound for a real training run. `--experiment` also times `run_experiment` (setup i) itself with
and without the recorder. Prints the overhead ratio against the 1.10 budget, the cost per drawn action and file sizes.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import tasks  # noqa: E402, F401  (registers the gymnasium ids)
from imitq.recording import make_recorder  # noqa: E402
from robosapien_io.args import ENV_SEED, SEED_MAX, Parser, int_at_least  # noqa: E402
from tasks.rerun_world import WorldLogger  # noqa: E402

BUDGET = 1.10


class Clock:
    """Wall and CPU seconds of a block."""

    def __enter__(self) -> Clock:
        self.wall0, self.cpu0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall, self.cpu = time.perf_counter() - self.wall0, time.process_time() - self.cpu0


def run_loop(envs: dict[str, gym.Env], trials: int, actions: int, seed: int, callbacks: list,
             ) -> tuple[tuple[float, float], int]:
    """(wall, CPU) seconds of `trials` trials, and the number of actions taken."""
    rng = np.random.default_rng(seed)
    n = 0
    clock = Clock().__enter__()
    for cb in callbacks:
        cb.on_run_start({"setup": "bench", "seed": seed}, None)
    for trial in range(trials):
        for j, kind in enumerate(("training", "scoring")):
            env = envs[kind]
            ep = 2 * trial + j
            env.reset(seed=seed * 1000 + ep)
            for cb in callbacks:
                cb.on_episode_start(trial, kind, ep, env)
            ret, k, outcome = 0.0, 0, None
            while k < actions:
                a = int(rng.integers(4))
                _, r, term, trunc, info = env.step(a)
                ret += r
                k += 1
                for cb in callbacks:
                    cb.on_step(env, a, r, info)
                if term or trunc:
                    outcome = info.get("outcome")
                    break
            n += k
            for cb in callbacks:
                cb.on_episode_end(trial, kind, ep, outcome or "cut", ret, k, 3.6 * k, 0.0)
    for cb in callbacks:
        cb.on_run_end()
    clock.__exit__()
    return (clock.wall, clock.cpu), n


def _best(times: list[tuple[float, float]]) -> tuple[float, float]:
    return min(t[0] for t in times), min(t[1] for t in times)


def _verdict(ratio: float) -> str:
    return f"[{'PASS' if ratio <= BUDGET else 'FAIL'} vs {BUDGET:.2f}]"


def bench_loop(args: argparse.Namespace, out_dir: Path) -> float:
    envs = {"training": gym.make("RoboSapien/Training-v0"), "scoring": gym.make("RoboSapien/ScoringTest-v0")}
    warm = make_recorder(str(out_dir / "warm.rrd"), run_dir=out_dir, every=1, world_logger=WorldLogger())
    run_loop(envs, 1, 2, 99, [warm])  # warm-up: imports, model compilation, caches
    base, rec, full = [], [], []
    n_actions = size = full_size = 0
    for r in range(args.repeats):
        t, n_actions = run_loop(envs, args.trials, args.actions, args.seed, [])
        base.append(t)
        path = out_dir / f"every{args.every}_{r}.rrd"
        recorder = make_recorder(str(path), run_dir=out_dir, every=args.every, world_logger=WorldLogger())
        rec.append(run_loop(envs, args.trials, args.actions, args.seed, [recorder])[0])
        size = path.stat().st_size
        path_full = out_dir / f"every1_{r}.rrd"
        recorder = make_recorder(str(path_full), run_dir=out_dir, every=1, world_logger=WorldLogger())
        full.append(run_loop(envs, args.trials, args.actions, args.seed, [recorder])[0])
        full_size = path_full.stat().st_size
    for env in envs.values():
        env.close()
    (bw, bc), (rw, rc), (fw, fc) = _best(base), _best(rec), _best(full)
    print(f"loop: {args.trials} trials, {n_actions} actions per pass, best of {args.repeats} alternating repeats")
    print(f"  baseline (no recorder)         wall {bw:7.2f} s  cpu {bc:7.2f} s  ({1e3 * bc / n_actions:.1f} ms cpu/action)")
    print(f"  recorder every={args.every:<3d}           wall {rw:7.2f} s  cpu {rc:7.2f} s  "
          f"ratio cpu {rc / bc:.3f} wall {rw / bw:.3f} {_verdict(rc / bc)}  file {size / 1e6:.2f} MB")
    print(f"  recorder every=1 (worst case)  wall {fw:7.2f} s  cpu {fc:7.2f} s  "
          f"ratio cpu {fc / bc:.3f} wall {fw / bw:.3f}  file {full_size / 1e6:.2f} MB")
    print(f"  per drawn action: {1e3 * (fc - bc) / n_actions:.2f} ms cpu, {full_size / n_actions / 1e3:.1f} kB")
    return rc / bc


def bench_experiment(args: argparse.Namespace, out_dir: Path) -> float:
    from imitq.agent import AgentConfig
    from imitq.cli import soccer_state_spec
    from imitq.experiment import ExperimentConfig, run_experiment

    spec = soccer_state_spec()
    # Warm-up, untimed, with the recorder (so both modes' code has run): imports, the learner's compilation, caches.
    # Without it the first timed run, always a baseline, carried them, and a small run's ratio came out far below 1.
    warm_dir = out_dir / "exp_warm"
    run_experiment(ExperimentConfig(agent=AgentConfig(setup="i"), trials=1, seed=args.seed, max_steps=2), warm_dir,
                   spec, callbacks=[make_recorder("run.rrd", run_dir=warm_dir, every=1, world_logger=WorldLogger())])
    times: dict[str, list[tuple[float, float]]] = {"base": [], "rec": []}
    for r in range(args.repeats):
        # The order alternates across repeats, so neither mode is always the one after the other's (file caches, heat).
        for mode in ("base", "rec") if r % 2 == 0 else ("rec", "base"):
            run_dir = out_dir / f"exp_{mode}_{r}"
            cfg = ExperimentConfig(agent=AgentConfig(setup="i"), trials=args.trials, seed=args.seed,
                                   max_steps=args.actions)
            callbacks = []
            if mode == "rec":
                callbacks = [make_recorder("run.rrd", run_dir=run_dir, every=args.every, world_logger=WorldLogger())]
            with Clock() as clock:
                run_experiment(cfg, run_dir, spec, callbacks=callbacks)
            times[mode].append((clock.wall, clock.cpu))
    (bw, bc), (rw, rc) = _best(times["base"]), _best(times["rec"])
    print(f"run_experiment setup i, {args.trials} trials, at most {args.actions} actions per episode, best of "
          f"{args.repeats} repeats in alternating order after a warm-up:")
    print(f"  without recorder  wall {bw:7.2f} s  cpu {bc:7.2f} s")
    print(f"  --rerun-every {args.every:<3d} wall {rw:7.2f} s  cpu {rc:7.2f} s  ratio cpu {rc / bc:.3f} wall {rw / bw:.3f} "
          f"{_verdict(rc / bc)}")
    return rc / bc


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int_at_least(1), default=10)
    p.add_argument("--actions", type=int_at_least(1), default=30, help="cap on actions per episode")
    p.add_argument("--every", type=int_at_least(1), default=10)
    p.add_argument("--repeats", type=int_at_least(1), default=3)
    p.add_argument("--seed", type=ENV_SEED, default=0)
    p.add_argument("--experiment", action="store_true", help="also time run_experiment with and without the recorder")
    args = p.parse_args(argv)
    if 1000 * args.seed + 2 * args.trials - 1 > SEED_MAX:  # episode k of the loop resets with 1000 * seed + k
        p.error(f"--seed: episode k is reset with seed 1000 * seed + k, at most {SEED_MAX}; got seed {args.seed} with "
                f"{args.trials} trials")
    print(f"bench_rerun: {time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores, python {sys.version.split()[0]}")
    with tempfile.TemporaryDirectory(prefix="bench_rerun_") as tmp:
        ratio = bench_loop(args, Path(tmp))
        if args.experiment:
            ratio = max(ratio, bench_experiment(args, Path(tmp)))
    return 0 if ratio <= BUDGET else 1


if __name__ == "__main__":
    raise SystemExit(main())
