"""stable-baselines3 on the soccer envs: DQN on Training-v0, evaluated on ScoringTest-v0; PPO on a vector env.

    pip install -e ".[peers]"            # stable-baselines3 and its torch; never a core dependency
    python examples/sb3_dqn.py --dqn-steps 2000 --ppo-steps 512 --seed 0

One env step is a 3.6 s macro action (about 80 per second on one core), so these budgets are a smoke run, not a
trained policy: the paper's learner needs about 200 trials of up to 84 actions (`imitq train`). No GL backend needs
choosing: nothing here renders, and `tasks` makes no GL context before a frame is rendered (README, Troubleshooting).
"""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np

import tasks  # registers the RoboSapien/* ids
from tasks.gait import MACRO_DURATION

N_POSITIONS = 10  # the scoring test's fixed ball positions


def _require_sb3():
    try:
        import stable_baselines3
    except ImportError:
        print('examples/sb3_dqn.py: stable-baselines3 is not installed; install the peers extra: pip install ".[peers]"',
              file=sys.stderr)
        sys.exit(2)
    return stable_baselines3


def evaluate_scoring(model, seed: int) -> dict[str, float]:
    """Run the model once from each of the ten scoring positions through `Monitor`; success rate and mean duration."""
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make(tasks.GYM_IDS["scoring_test"]))
    outcomes = []
    obs, _ = env.reset(seed=seed, options={"position": 0})
    for k in range(N_POSITIONS):
        if k:
            obs, _ = env.reset(options={"position": k})
        done, info = False, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(int(action))
            done = terminated or truncated
        outcomes.append(info["outcome"])
    lengths = np.asarray(env.get_episode_lengths(), dtype=float)
    success = np.asarray([o == "success" for o in outcomes])
    result = {"success_rate": float(success.mean()), "mean_return": float(np.mean(env.get_episode_rewards())),
              "mean_success_s": float(lengths[success].mean() * MACRO_DURATION) if success.any() else float("nan")}
    env.close()
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dqn-steps", type=int, default=2000, help="DQN environment steps on Training-v0")
    ap.add_argument("--ppo-steps", type=int, default=512, help="PPO environment steps (all vector envs together)")
    ap.add_argument("--n-envs", type=int, default=2, help="worlds in PPO's vector env")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    for name in ("dqn_steps", "ppo_steps", "n_envs"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')}: expected a positive integer, got {getattr(args, name)}")
    _require_sb3()
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.env_util import make_vec_env

    train_env = gym.make(tasks.GYM_IDS["training"])
    dqn = DQN("MlpPolicy", train_env, seed=args.seed, learning_starts=min(500, args.dqn_steps // 2),
              train_freq=4, target_update_interval=500, exploration_fraction=0.5, verbose=0)
    dqn.learn(total_timesteps=args.dqn_steps)
    print("DQN on Training-v0, evaluated on ScoringTest-v0:", evaluate_scoring(dqn, args.seed))

    # SB3 trains on its own VecEnv type; make_vec_env wraps each world in Monitor.
    venv = make_vec_env(tasks.GYM_IDS["training"], n_envs=args.n_envs, seed=args.seed)
    n_steps = max(8, args.ppo_steps // args.n_envs)
    ppo = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=min(64, n_steps * args.n_envs), seed=args.seed, verbose=0)
    ppo.learn(total_timesteps=args.ppo_steps)
    venv.close()
    print("PPO on a vector env of Training-v0, evaluated on ScoringTest-v0:", evaluate_scoring(ppo, args.seed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
