"""Steps per second of ``UAM-v0`` (80 targets/km^2, random actions) beside ``CartPole-v1``, measured in the same run.

Both environments are made with ``gymnasium.make`` and stepped alternately in rounds, so a noisy machine
slows both alike; the ratio is the figure to compare.

    python benchmarks/env_step.py --json out.json
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import sb3_uam  # noqa: F401  (registers UAM-v0)


def steps_per_second(env: gym.Env, n_steps: int, seed: int) -> float:
    """Step ``env`` with random actions for ``n_steps``, resetting on episode end; return steps per second."""
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, env.action_space.n, n_steps)
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="UAM steps per round (CartPole runs 10x as many)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--density", type=float, default=80.0)
    parser.add_argument("--json", type=str, default=None)
    args = parser.parse_args()
    uam = gym.make("UAM-v0", density=args.density)
    cartpole = gym.make("CartPole-v1")
    steps_per_second(uam, 200, 0)  # compile the kernels before timing
    uam_rates, cartpole_rates = [], []
    for r in range(args.rounds):
        uam_rates.append(steps_per_second(uam, args.steps, r))
        cartpole_rates.append(steps_per_second(cartpole, 10 * args.steps, r))
    result = {
        "uam_steps_per_s": float(np.median(uam_rates)),
        "cartpole_steps_per_s": float(np.median(cartpole_rates)),
        "ratio": float(np.median(np.array(uam_rates) / np.array(cartpole_rates))),
        "density": args.density,
        "rounds": args.rounds,
        "steps_per_round": args.steps,
    }
    print(json.dumps(result, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
