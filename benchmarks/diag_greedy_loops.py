"""Diagnosis: how the greedy policy fails on the scoring test (imitq/README.md, "Why iv does not start at 90 %, and
why the values run away at gamma >= 0.99").

It runs the ten scoring positions greedily on the simulation, once for a policy and once for the hand-coded behaviour,
and for each episode prints the outcome, the action string (0 forward, 1 backward, 2 turn_right, 3 turn_left), and the
longest *dither*: a stretch in which the robot alternates two opposite actions (2/3 or 0/1), so that it ends each
pair about where it began. For the first dither it also prints the state (ball angle and distance, goal angle) and
the four Q values where it starts, and the action gap (best minus second-best Q).

The policy is either a run folder / policy file (`--policy`), or setup iv's agent after `--passes` reversed replays of
its memory, which holds only the teacher episodes (what its first episodes start from):

    .venv/bin/python benchmarks/diag_greedy_loops.py --teacher-data logs/teacher --passes 1
    .venv/bin/python benchmarks/diag_greedy_loops.py --policy logs/reproduce/runs/setup-iii_gamma0.98_seed1

About 10 s per policy on one core.
"""

from __future__ import annotations

import os

import numpy as np

from imitq.config import AgentConfig
from imitq.flags import Parser, option_type
from robosapien_io.args import ENV_SEED, int_at_least

OPPOSITE = {0: 1, 1: 0, 2: 3, 3: 2}
MIN_DITHER = 6  # actions; shorter alternations happen in ordinary approach manoeuvres


def longest_dither(actions: np.ndarray) -> tuple[int, int]:
    """(start, length) of the longest stretch a, opp(a), a, opp(a), ... in `actions`; (0, 0) if none of 2 or more."""
    best, run_start, run = (0, 0), 0, 1
    for t in range(1, len(actions)):
        if OPPOSITE[int(actions[t - 1])] == int(actions[t]):
            run += 1
        else:
            run_start, run = t, 1
        if run >= 2 and run > best[1]:
            best = (run_start, run)
    return best


def main(argv: list[str] | None = None) -> None:
    ap = Parser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", help="run folder or policy file (else: an agent from --teacher-data)")
    ap.add_argument("--teacher-data", help="teacher dataset for the pre-trained agent")
    ap.add_argument("--passes", type=int_at_least(0), default=1, help="replays of the teacher-filled memory before acting")
    ap.add_argument("--gamma", type=option_type(AgentConfig, "gamma"), default=0.98)
    ap.add_argument("--seed", type=ENV_SEED, default=0, help="reset seeds of the scoring episodes")
    args = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")

    import gymnasium as gym

    import imitq
    import tasks  # noqa: F401  (registers the envs)
    from imitq.agent import Agent, setup_config
    from imitq.cli_world import soccer_state_spec
    from imitq.dataset import TeacherDataError, load_teacher_episodes
    from imitq.envs import adapt
    from imitq.experiment import SCORING, SCORING_ID, derive_seed, run_episode
    from imitq.policy import PolicyFileError
    from tasks import state as S  # noqa: N812
    from tasks.behaviors import HandCodedPolicy

    spec = soccer_state_spec()
    if args.policy:
        try:
            policy = imitq.load_policy(args.policy)
        except PolicyFileError as exc:
            ap.error(f"--policy: {exc}")
        act, q_of, label = policy.act, policy.q_values, args.policy
    else:
        if not args.teacher_data:
            ap.error("give --policy or --teacher-data")
        try:
            teacher = load_teacher_episodes(args.teacher_data, state_dim=spec.dim, n_actions=4)
        except TeacherDataError as exc:
            ap.error(f"--teacher-data: {exc}")
        cfg = setup_config("iv", gamma=args.gamma)
        agent = Agent(spec, cfg, teacher, seed=0)
        for _ in range(args.passes):
            agent.memory.replay(agent.q, cfg.gamma, cfg.eta)
        act, q_of = agent.q.greedy, agent.q.q_values
        label = f"setup iv's agent after {args.passes} replays of its teacher-filled memory"
    env = adapt(gym.make(SCORING_ID))
    ia, idist, ig = S.INDEX["ball_angle"], S.INDEX["ball_dist"], S.INDEX["goal_angle"]

    for name, choose in ((label, act), ("hand-coded", None)):
        print(f"\n== {name}")
        print("pos  outcome   actions  longest dither (start, length)  action string")
        wins, dithers = 0, 0
        for pos in range(10):
            fn = HandCodedPolicy() if choose is None else choose  # a fresh hand-coded behaviour per episode
            r = run_episode(env, fn, seed=derive_seed(args.seed, pos, SCORING), options={"position": pos})
            a = r.episode.actions
            start, length = longest_dither(a)
            wins += r.outcome == "success"
            dithers += length >= MIN_DITHER
            print(f"{pos:>3}  {r.outcome:<8} {r.n_actions:>8}  {start:>5}, {length:<24} {''.join(map(str, a))}")
            if choose is not None and length >= MIN_DITHER:
                s = r.episode.states[start]
                qv = np.sort(q_of(s))
                print(f"       dither starts at ball angle {s[ia]:+.2f} rad, ball {s[idist]:.2f} m, goal angle "
                      f"{s[ig]:+.2f} rad; Q = {np.round(q_of(s), 1)}, action gap {qv[-1] - qv[-2]:.1f}")
        print(f"successes {wins}/10, episodes with a dither of >= {MIN_DITHER} actions: {dithers}/10")


if __name__ == "__main__":
    main()
