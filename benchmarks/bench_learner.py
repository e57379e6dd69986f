"""Learner speed: reversed-replay throughput (features cached, Q evaluation + update) on one core, against a plain numpy
baseline measured in the same run; optionally (--sim) one setup-iv run on the real simulation and the share of its wall
time spent outside physics (env.reset + env.step).

    .venv/bin/python benchmarks/bench_learner.py [--episodes 36] [--length 40] [--repeats 20]
    .venv/bin/python benchmarks/bench_learner.py --sim [--trials 200] [--teacher-data DIR] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import secrets
import time
from pathlib import Path

import numpy as np

from robosapien_io.args import Parser, int_at_least

os.environ.setdefault("MUJOCO_GL", "egl")


def soccer_spec():
    from imitq.cli_world import soccer_state_spec

    return soccer_state_spec()


def bench_replay(episodes: int, length: int, repeats: int) -> dict:
    from imitq.agent import build_q, setup_config
    from imitq.replay import EncodedEpisode, Episode, reverse_replay

    spec = soccer_spec()
    cfg = setup_config("iv")
    q = build_q(spec, cfg)
    rng = np.random.default_rng(0)
    items = []
    for _ in range(episodes):
        states = rng.uniform(spec.low, spec.high, (length + 1, spec.dim))
        ep = Episode(states, rng.integers(0, 4, length), -np.ones(length), True)
        items.append(EncodedEpisode.build(ep, q))
    reverse_replay(q, items[0], cfg.gamma, cfg.eta)  # compile outside the timing
    n = episodes * length

    def timed(fn) -> tuple[float, float]:
        """Best wall and best CPU time of `repeats` calls: the machine is shared, so CPU time is the cleaner figure."""
        best_w = best_c = float("inf")
        for _ in range(repeats):
            w0, c0 = time.perf_counter(), time.process_time()
            fn()
            best_w, best_c = min(best_w, time.perf_counter() - w0), min(best_c, time.process_time() - c0)
        return best_w, best_c

    def replay_all() -> None:
        for it in items:
            reverse_replay(q, it, cfg.gamma, cfg.eta)

    rw, rc = timed(replay_all)

    # baseline, same run: plain numpy, vectorised over the whole memory: gather the weight rows of every cached
    # (state, encoding) and dot them with the activations -- the Q values of all actions of all stored states, i.e.
    # the memory traffic of the max_a' Q(s', a') half of each replayed transition, without any update.
    big_idx = np.concatenate([it.enc.idx for it in items])  # (S, n_enc, K)
    big_act = np.concatenate([it.enc.act for it in items])
    W = q.W  # noqa: N806

    def numpy_q() -> None:
        for a in range(0, big_idx.shape[0], 64):  # chunks keep the gathered block in cache like the kernel's rows
            np.einsum("tek,tekc->tec", big_act[a:a + 64], W[big_idx[a:a + 64]])

    bw, bc = timed(numpy_q)
    n_states = big_idx.shape[0]
    replay_tps, replay_tps_cpu = n / rw, n / rc
    base_sps, base_sps_cpu = n_states / bw, n_states / bc
    # encoding (cached once per stored state) and the online per-action cost
    states = rng.uniform(spec.low, spec.high, (length + 1, spec.dim))
    t0 = time.perf_counter()
    for _ in range(repeats):
        q.encode(states)
    enc_sps = repeats * (length + 1) / (time.perf_counter() - t0)
    from imitq.agent import Agent

    agent = Agent(spec, setup_config("iii"), seed=0)
    agent.begin_episode(states[0])
    agent.observe(agent.act(), -1.0, states[1], False)  # compile the online kernel outside the timing
    agent.begin_episode(states[0])
    t0 = time.perf_counter()
    for t in range(length):
        a = agent.act()
        agent.observe(a, -1.0, states[t + 1], False)
    online_ms = 1e3 * (time.perf_counter() - t0) / length
    return {
        "features_per_state_active": int(q.features.n_active), "generic_features": 2 * q.features.n_generic,
        "weights": int(q.W.size), "replay_transitions_per_s": replay_tps, "replay_transitions_per_cpu_s": replay_tps_cpu,
        "baseline_numpy_states_per_s": base_sps, "baseline_numpy_states_per_cpu_s": base_sps_cpu,
        "ratio_replay_vs_numpy": replay_tps_cpu / base_sps_cpu,
        "load_average_1min": os.getloadavg()[0],
        "encode_states_per_s": enc_sps, "online_learner_ms_per_action": online_ms,
        "cached_bytes_per_state": int(items[0].enc.nbytes / (length + 1)),
    }


def new_run_dir(out: Path) -> Path:
    """A new folder bench-iv-XXXXXXXX in `out`, made as any new folder (0o777 less the umask, so others may read the
    run as they read the rest of `out`; tempfile.mkdtemp's is 0o700 whatever the umask)."""
    while True:
        run_dir = out / f"bench-iv-{secrets.token_hex(4)}"
        try:
            run_dir.mkdir()
        except FileExistsError:  # another run's name: draw again
            continue
        return run_dir


def bench_sim(trials: int, teacher_data: str | None, out: Path) -> dict:
    from imitq.agent import setup_config
    from imitq.cli_world import hand_coded
    from imitq.dataset import save_teacher_dataset
    from imitq.experiment import TRAINING_ID, ExperimentConfig, run_experiment
    from imitq.teaching import record_teacher_episodes

    out.mkdir(parents=True, exist_ok=True)  # main has made it (make_folder's one line); this is for other callers
    if teacher_data is None:
        teacher_data = str(out / "teacher")
        if not (Path(teacher_data) / "data").is_dir():
            eps = record_teacher_episodes(hand_coded(), TRAINING_ID, 36, seed=0, progress=False)
            save_teacher_dataset(teacher_data, eps, info={"teacher": "scripted"})
    cfg = ExperimentConfig(agent=setup_config("iv"), trials=trials, seed=0, teacher_data=teacher_data)
    run_dir = new_run_dir(out)
    t0 = time.perf_counter()
    s = run_experiment(cfg, run_dir, soccer_spec(), progress=True)
    wall = time.perf_counter() - t0
    tm = s["timing"]
    return {"trials": trials, "wall_s": wall, "env_s": tm["env_s"], "learner_s": tm["learner_s"],
            "outside_physics_share": (wall - tm["env_s"]) / wall, "actions": tm["actions"],
            "episodes": tm["episodes"], "final_success_rate": s["final_success_rate"],
            "mean_success_duration_s": s["mean_success_duration_s"], "run_dir": str(run_dir)}


def main(argv: list[str] | None = None) -> None:
    p = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int_at_least(1), default=36)
    p.add_argument("--length", type=int_at_least(1), default=40)
    p.add_argument("--repeats", type=int_at_least(1), default=20)
    p.add_argument("--sim", action="store_true", help="also time one setup-iv run on the real simulation")
    p.add_argument("--trials", type=int_at_least(1), default=200)
    p.add_argument("--teacher-data")
    p.add_argument("--out", default="logs/bench_learner")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    if a.sim:  # before the replay benchmark, not after it
        from robosapien_io.atomic import OutputPathError, make_folder

        try:
            make_folder(a.out, "benchmark folder", choose="choose another --out")
        except OutputPathError as exc:
            p.error(f"--out {exc}")
    res = {"machine": f"{platform.node()} {platform.processor() or platform.machine()}, {os.cpu_count()} cpus",
           "date": time.strftime("%Y-%m-%d %H:%M"), "replay": bench_replay(a.episodes, a.length, a.repeats)}
    r = res["replay"]
    print(f"reversed replay: {r['replay_transitions_per_cpu_s']:,.0f} transitions per CPU second on one core "
          f"({r['replay_transitions_per_s']:,.0f}/s wall, load average {r['load_average_1min']:.1f}); "
          f"{r['generic_features']} generic features, {r['features_per_state_active']} active (index, activation) "
          f"pairs per state, {r['weights']:,} weights")
    print(f"baseline, numpy gather+einsum of all actions' Q for the same cached states (no update): "
          f"{r['baseline_numpy_states_per_cpu_s']:,.0f} states per CPU second -> replay/baseline ratio "
          f"{r['ratio_replay_vs_numpy']:.2f}")
    print(f"feature encoding: {r['encode_states_per_s']:,.0f} states/s (state + mirror), online learner "
          f"{r['online_learner_ms_per_action']:.2f} ms/action, cache {r['cached_bytes_per_state']:,} B/state")
    if a.sim:
        from imitq.dataset import TeacherDataError

        try:
            res["sim"] = bench_sim(a.trials, a.teacher_data, Path(a.out))
        except TeacherDataError as exc:
            p.error(f"--teacher-data: {exc}")
        s = res["sim"]
        print(f"setup iv on the simulation, {s['trials']} trials: wall {s['wall_s']:.1f} s, physics {s['env_s']:.1f} s, "
              f"learner {s['learner_s']:.1f} s -> {100 * s['outside_physics_share']:.1f} % outside physics "
              f"({s['actions']} actions, final success rate {s['final_success_rate']:.2f})")
    if a.json:
        print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
