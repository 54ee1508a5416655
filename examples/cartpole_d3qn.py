"""Train D3QN (dueling + double DQN) on CartPole-v1 and print its learning curve as JSON.

The policy is evaluated (greedy actions) every ``--eval-freq`` steps, and before training,
on ``--n-eval-episodes`` episodes whose reset seeds are 500000, 500001, ...
so that every evaluation (and every run) uses the same initial states.

Hyperparameters are rl-zoo3's tuned DQN ones for CartPole-v1.

Usage::

    python examples/cartpole_d3qn.py --timesteps 50000 --seed 0 --json cartpole_d3qn.json

The JSON (``{"timesteps": [...], "mean_return": [...], "seed": ..., "budget": ..., ...}``) is printed
to stdout; the progress bar goes to stderr.
"""

import argparse
import json
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from tqdm import tqdm

from sb3_uam.d3qn import D3QN

ENV_ID = "CartPole-v1"
EVAL_SEED_START = 500_000

# rl-zoo3 hyperparams/dqn.yml, CartPole-v1 entry
HYPERPARAMS: dict[str, Any] = dict(
    learning_rate=2.3e-3,
    batch_size=64,
    buffer_size=100_000,
    learning_starts=1_000,
    gamma=0.99,
    target_update_interval=10,
    train_freq=256,
    gradient_steps=128,
    exploration_fraction=0.16,
    exploration_final_eps=0.04,
    policy_kwargs=dict(net_arch=[256, 256]),
)


def evaluate(model: D3QN, env: gym.Env, n_episodes: int, seed_start: int = EVAL_SEED_START) -> list[float]:
    """
    Run greedy episodes, the i-th one reset with seed ``seed_start + i``.

    :param model: The agent
    :param env: Evaluation environment (not vectorized)
    :param n_episodes: Number of episodes
    :param seed_start: Seed of the first episode
    :return: The undiscounted return of each episode
    """
    returns = []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed_start + episode)
        done, episode_return = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(int(action))
            episode_return += float(reward)
            done = terminated or truncated
        returns.append(episode_return)
    return returns


class SeededEvalCallback(BaseCallback):
    """
    Evaluate the agent every ``eval_freq`` steps on episodes with fixed seeds.

    :param eval_env: Evaluation environment (not vectorized)
    :param eval_freq: Evaluate every ``eval_freq`` calls to ``env.step()``
    :param n_eval_episodes: Number of episodes per evaluation
    :param verbose: Verbosity level: 0 no output, 1 one line per evaluation (on stderr)
    """

    def __init__(self, eval_env: gym.Env, eval_freq: int, n_eval_episodes: int = 20, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.eval_env = eval_env
        self.eval_freq = eval_freq
        self.n_eval_episodes = n_eval_episodes
        self.timesteps: list[int] = []
        self.mean_returns: list[float] = []
        self.std_returns: list[float] = []

    def _evaluate(self) -> None:
        returns = evaluate(self.model, self.eval_env, self.n_eval_episodes)  # type: ignore[arg-type]
        self.timesteps.append(int(self.num_timesteps))
        self.mean_returns.append(float(np.mean(returns)))
        self.std_returns.append(float(np.std(returns)))
        self.logger.record("eval/mean_reward", self.mean_returns[-1])
        if self.verbose >= 1:
            print(
                f"step={self.num_timesteps} mean_return={self.mean_returns[-1]:.1f} +/- {self.std_returns[-1]:.1f}",
                file=sys.stderr,
            )

    def _on_training_start(self) -> None:
        self._evaluate()

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq == 0:
            self._evaluate()
        return True

    def _on_training_end(self) -> None:
        if not self.timesteps or self.timesteps[-1] != self.num_timesteps:
            self._evaluate()


class StderrProgressBarCallback(BaseCallback):
    """
    Progress bar on stderr (SB3's ``progress_bar=True`` writes to stdout, where the JSON goes).
    """

    def __init__(self) -> None:
        super().__init__()
        self.pbar: tqdm | None = None

    def _on_training_start(self) -> None:
        self.pbar = tqdm(total=self.locals["total_timesteps"] - self.model.num_timesteps, file=sys.stderr, unit="step")

    def _on_step(self) -> bool:
        assert self.pbar is not None
        self.pbar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        assert self.pbar is not None
        self.pbar.close()


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=50_000, help="Training budget (environment steps)")
    parser.add_argument("--seed", type=int, default=0, help="Seed of the agent and of the training env")
    parser.add_argument("--eval-freq", type=int, default=2_500, help="Evaluate every N environment steps")
    parser.add_argument("--n-eval-episodes", type=int, default=20, help="Episodes per evaluation")
    parser.add_argument("--no-double-q", action="store_true", help="Use DQN's max target instead of double Q-learning")
    parser.add_argument("--no-dueling", action="store_true", help="Use a plain Q-Network instead of the dueling one")
    parser.add_argument("--json", type=str, default=None, help="Also write the learning curve to this path")
    parser.add_argument("--no-progress-bar", action="store_true", help="Disable the progress bar")
    parser.add_argument("--verbose", type=int, default=1, help="1: one line per evaluation on stderr")
    args = parser.parse_args(argv)

    model = D3QN(
        "MlpPolicy",
        ENV_ID,
        double_q=not args.no_double_q,
        dueling=not args.no_dueling,
        seed=args.seed,
        **HYPERPARAMS,
    )
    eval_callback = SeededEvalCallback(
        gym.make(ENV_ID), eval_freq=args.eval_freq, n_eval_episodes=args.n_eval_episodes, verbose=args.verbose
    )
    callbacks: list[BaseCallback] = [eval_callback]
    if not args.no_progress_bar:
        callbacks.append(StderrProgressBarCallback())

    start_time = time.time()
    model.learn(total_timesteps=args.timesteps, callback=CallbackList(callbacks))
    wall_time = time.time() - start_time

    result = {
        "algo": "D3QN",
        "env": ENV_ID,
        "double_q": model.double_q,
        "dueling": model.dueling,
        "seed": args.seed,
        "budget": args.timesteps,
        "n_eval_episodes": args.n_eval_episodes,
        "eval_seed_start": EVAL_SEED_START,
        "timesteps": eval_callback.timesteps,
        "mean_return": eval_callback.mean_returns,
        "std_return": eval_callback.std_returns,
        "final_mean_return": eval_callback.mean_returns[-1],
        "wall_time_s": round(wall_time, 1),
        "hyperparams": {**HYPERPARAMS, "policy_kwargs": str(HYPERPARAMS["policy_kwargs"])},
    }
    print(json.dumps(result))
    if args.json is not None:
        with open(args.json, "w") as file:
            json.dump(result, file, indent=2)
    return result


if __name__ == "__main__":
    main()
