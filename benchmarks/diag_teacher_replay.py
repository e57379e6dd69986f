"""Diagnosis: what reversed replay of the teacher episodes alone does to the values (imitq/README.md, "Why iv does not
start at 90 %, and why the values run away at gamma >= 0.99"). No simulation: it reads a teacher dataset and replays
it the way setup ii does after every episode.

For each discount and each update rule it reports, after 1, 5, 10, 20 and 40 passes over the teacher episodes:

- `mean max Q`: the mean of max_a Q(s, a) over the teacher's states, against `return`, the mean of the teacher's own
  discounted return from those states (what a correct value of the teacher's policy would read);
- `agree`: the share of the teacher's states where the greedy action is the teacher's action.

Rules: `q` is the paper's Q-learning target r + gamma max_a' Q(s', a'); `sarsa` bootstraps from the teacher's next action
instead (evaluation of the teacher's policy). Where `q` climbs far above `return` and `sarsa` does not, the values run
away through the max over actions the teacher never took (generalisation from the features), not through the step.
Last, a ridge least-squares fit of the teacher's actions on the same features (one-vs-rest on one-hot targets, the states
of the first 30 episodes, penalty 1) says whether the representation can express the teacher's policy at all: its
agreement on the training states and on the remaining episodes' states, beside always answering the commonest action.

    .venv/bin/python benchmarks/diag_teacher_replay.py --teacher-data logs/teacher [--etas 0.2 0.1 0.05]
"""

from __future__ import annotations

import time

import numpy as np

from imitq.agent import build_q, setup_config
from imitq.cli_world import soccer_state_spec
from imitq.config import AgentConfig
from imitq.dataset import TeacherDataError, load_teacher_episodes
from imitq.flags import Parser, option_type
from imitq.q import Encoded
from imitq.replay import EncodedEpisode, reverse_replay
from robosapien_io.args import int_at_least

CHECKPOINTS = (1, 5, 10, 20, 40)
TRAIN_EPISODES = 30  # the ridge fit's training episodes by default (the docstring's "first 30 episodes")


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = sum_k gamma^k r_{t+k} for every t of one (terminal) episode."""
    g, out = 0.0, np.empty_like(rewards)
    for t in range(len(rewards) - 1, -1, -1):
        g = rewards[t] + gamma * g
        out[t] = g
    return out


def sarsa_replay(q, item: EncodedEpisode, gamma: float, eta: float) -> None:
    """Reversed replay with the teacher's next action in the target (policy evaluation of the teacher)."""
    ep, enc = item.episode, item.enc
    n = len(ep)
    for t in range(n - 1, -1, -1):
        if t == n - 1:
            target = ep.rewards[t] if ep.terminal else ep.rewards[t] + gamma * q.q_from_encoded(enc, t + 1).max()
        else:
            target = ep.rewards[t] + gamma * q.q_from_encoded(enc, t + 1)[int(ep.actions[t + 1])]
        sub = Encoded(enc.idx[t:t + 2], enc.act[t:t + 2], enc.canon[t:t + 2], enc.sqn[t:t + 2], enc.cross[t:t + 2])
        q.update(sub, np.array([int(ep.actions[t])]), np.array([float(target)]), True, 0.0, eta, reverse=False)


def measure(q, items: list[EncodedEpisode]) -> tuple[float, float]:
    qmax, agree, n = 0.0, 0, 0
    for it in items:
        for t in range(len(it.episode)):
            qa = q.q_from_encoded(it.enc, t)
            qmax += qa.max()
            agree += int(np.argmax(qa) == it.episode.actions[t])
            n += 1
    return qmax / n, agree / n


def run_rule(rule: str, gamma: float, episodes, spec, eta: float | None = None, shared: bool = True,
             ) -> list[tuple[int, float, float]]:
    cfg = setup_config("ii", gamma=gamma, eta=eta, shared_state_features=shared)
    q = build_q(spec, cfg)
    items = [EncodedEpisode.build(e, q) for e in episodes]
    rows = []
    for p in range(1, max(CHECKPOINTS) + 1):
        for it in items:
            if rule == "sarsa":
                sarsa_replay(q, it, gamma, cfg.eta)
            else:
                reverse_replay(q, it, gamma, cfg.eta)
        if p in CHECKPOINTS:
            rows.append((p, *measure(q, items)))
    return rows


def dense_features(q, enc) -> np.ndarray:
    """phi(s) of every state of `enc` (the unmirrored encoding) as a dense (T, features.size) matrix."""
    idx, act = enc.idx[:, 0, :], enc.act[:, 0, :]
    x = np.zeros((idx.shape[0], q.W.shape[0]))
    np.add.at(x, (np.repeat(np.arange(idx.shape[0]), idx.shape[1]), idx.reshape(-1)), act.reshape(-1))
    return x


def lstsq_agreement(episodes, spec, n_train: int, ridge: float) -> tuple[float, float, float]:
    q = build_q(spec, setup_config("ii"))

    def xy(eps):
        xs = [dense_features(q, q.encode(e.states[:-1])) for e in eps]
        return np.concatenate(xs), np.concatenate([e.actions for e in eps])

    x_tr, y_tr = xy(episodes[:n_train])
    x_te, y_te = xy(episodes[n_train:])
    onehot = np.eye(4)[y_tr]
    # solved through the Gram matrix: far fewer states than features. Without the penalty the fit interpolates the
    # training states and generalises worse than the commonest action (about 30 % held-out).
    gram = x_tr @ x_tr.T
    w = x_tr.T @ np.linalg.solve(gram + ridge * np.eye(len(gram)), onehot)
    common = np.bincount(y_tr).argmax()
    return (float(np.mean(np.argmax(x_tr @ w, 1) == y_tr)), float(np.mean(np.argmax(x_te @ w, 1) == y_te)),
            float(np.mean(y_te == common)))


def main(argv: list[str] | None = None) -> None:
    ap = Parser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--teacher-data", required=True, metavar="DIR")
    ap.add_argument("--gammas", nargs="+", type=option_type(AgentConfig, "gamma"), default=[0.98, 0.99, 1.0])
    ap.add_argument("--rules", nargs="+", choices=("q", "sarsa"), default=["q", "sarsa"])
    ap.add_argument("--etas", nargs="+", type=option_type(AgentConfig, "eta"), default=[setup_config("ii").eta],
                    help="step sizes to replay with (default: the paper's; smaller ones slow a runaway but do not stop it)")
    ap.add_argument("--train-episodes", type=int_at_least(1), default=None,
                    help=f"episodes the least-squares fit sees, the rest are held out (default {TRAIN_EPISODES}, or all "
                         "but one of a smaller dataset)")
    ap.add_argument("--ridge", type=float, default=1.0, help="penalty of the least-squares fit")
    ap.add_argument("--no-shared-state-features", action="store_true",
                    help="replay without the state-only features all actions share (the runaway's main channel)")
    args = ap.parse_args(argv)

    spec = soccer_state_spec()
    try:
        episodes = load_teacher_episodes(args.teacher_data, state_dim=spec.dim)
    except TeacherDataError as exc:
        ap.error(f"--teacher-data: {exc}")
    # Found out now, not after the replays: the fit needs a training episode and a held-out one.
    if len(episodes) < 2:
        ap.error(f"--teacher-data: {len(episodes)} episode(s); the ridge fit needs 2 or more (training and held-out)")
    if args.train_episodes is not None and args.train_episodes > len(episodes) - 1:
        ap.error(f"--train-episodes: expected at most {len(episodes) - 1} (the dataset's {len(episodes)} episodes less "
                 f"one held out), got {args.train_episodes}")
    n_train = args.train_episodes if args.train_episodes is not None else min(TRAIN_EPISODES, len(episodes) - 1)
    print(f"{len(episodes)} teacher episodes, {sum(len(e) for e in episodes)} transitions")
    for gamma in args.gammas:
        ret = np.mean(np.concatenate([discounted_returns(e.rewards, gamma) for e in episodes]))
        print(f"\ngamma {gamma:g}: teacher's mean discounted return from its states {ret:.0f}")
        print(f"{'rule':>9} {'eta':>5} {'passes':>6} {'mean max Q':>12} {'agree':>6}")
        for rule in args.rules:
            for eta in args.etas:
                t0 = time.perf_counter()
                for p, qmax, agree in run_rule(rule, gamma, episodes, spec, eta,
                                               shared=not args.no_shared_state_features):
                    print(f"{rule:>9} {eta:>5g} {p:>6} {qmax:>12.0f} {agree:>6.0%}")
                print(f"{'':>9} ({time.perf_counter() - t0:.1f} s)")
    tr, te, common = lstsq_agreement(episodes, spec, n_train, args.ridge)
    print(f"\nridge fit ({args.ridge:g}) of the teacher's actions on the features: agrees on {tr:.0%} of the {n_train} "
          f"training episodes' states and {te:.0%} of the {len(episodes) - n_train} held-out episodes' states "
          f"(the commonest action alone: {common:.0%})")


if __name__ == "__main__":
    main()
