"""Soak test: a long random rollout of ``UAM-v0`` and a long D3QN training, watching memory, NaNs and warnings.

A script, not a CI test. Two phases, each measured after its own warm-up:

* ``env``: ``--env-steps`` random-action steps of one ``gymnasium.make("UAM-v0")`` (resetting at episode ends);
  every observation and reward is checked for NaN / inf.
* ``train``: ``--train-steps`` of D3QN (``MultiInputPolicy``) on ``UAM-v0`` wrapped in ``VecCheckNan``; the loss
  and the final network parameters are checked for NaN / inf. The replay buffer fills during the first
  ``--buffer-size`` steps, which grows memory by design, so the memory baseline is taken once it is full.

Memory is the resident set size (``/proc/self/statm``, or ``resource`` where there is no ``/proc``), sampled
``--samples`` times per phase after ``gc.collect()``; the report gives the start and end RSS, their
difference and the least-squares slope over the samples (MB per 100k steps), and every warning issued.

    python benchmarks/soak.py --json soak.json                                   # 1e6 env steps, 2e5 training steps
    python benchmarks/soak.py --env-steps 200000 --train-steps 30000 --json soak.json  # a shorter run
"""

from __future__ import annotations

import argparse
import collections
import gc
import json
import math
import os
import platform
import resource
import sys
import time
import warnings
from typing import Any

import gymnasium as gym
import numpy as np

import sb3_uam  # noqa: F401  (registers UAM-v0)


def rss_mb() -> float:
    """Current resident set size [MB]."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # the peak: an upper bound, kB on Linux, bytes on macOS
        return peak / (2**20 if sys.platform == "darwin" else 2**10)


def sample_rss(step: int, samples: list[tuple[int, float]]) -> None:
    gc.collect()
    samples.append((step, rss_mb()))


def memory_summary(samples: list[tuple[int, float]]) -> dict[str, Any]:
    steps = np.array([s for s, _ in samples], dtype=float)
    rss = np.array([r for _, r in samples])
    slope = float(np.polyfit(steps, rss, 1)[0] * 1e5) if len(samples) >= 3 and np.ptp(steps) > 0 else float("nan")
    return {
        "rss_start_mb": round(float(rss[0]), 1),
        "rss_end_mb": round(float(rss[-1]), 1),
        "rss_growth_mb": round(float(rss[-1] - rss[0]), 1),
        "rss_max_mb": round(float(rss.max()), 1),
        "rss_slope_mb_per_100k_steps": round(slope, 3),
        "samples": [[int(s), round(float(r), 1)] for s, r in samples],
    }


def warning_summary(caught: list[warnings.WarningMessage]) -> list[dict[str, Any]]:
    counts = collections.Counter(
        f"{w.category.__name__}: {w.message} ({os.path.basename(w.filename)}:{w.lineno})" for w in caught
    )
    return [{"warning": text, "count": n} for text, n in counts.most_common()]


def soak_env(n_steps: int, density: float, seed: int, n_samples: int, warmup: int) -> dict[str, Any]:
    """Random actions through one env for ``warmup + n_steps`` steps; memory measured over the last ``n_steps``."""
    env = gym.make("UAM-v0", density=density)
    rng = np.random.default_rng(seed)
    outcomes: collections.Counter[str] = collections.Counter()
    bad_obs = bad_reward = 0
    samples: list[tuple[int, float]] = []
    every = max(n_steps // max(n_samples - 1, 1), 1)
    env.reset(seed=seed)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        start = None
        for step in range(-warmup, n_steps + 1):
            if step >= 0 and step % every == 0 or step == n_steps:
                sample_rss(step, samples)
                if step == 0:
                    start = time.perf_counter()
            if step == n_steps:
                break
            obs, reward, terminated, truncated, info = env.step(int(rng.integers(0, 9)))
            bad_obs += int(not all(np.isfinite(v).all() for v in obs.values()))
            bad_reward += int(not math.isfinite(reward))
            if terminated or truncated:
                if step >= 0:
                    outcomes[info["outcome"]] += 1
                env.reset()
        elapsed = time.perf_counter() - start
    env.close()
    return {
        "steps": n_steps,
        "warmup_steps": warmup,
        "density": density,
        "steps_per_second": round(n_steps / elapsed, 1),
        "episodes": sum(outcomes.values()),
        "outcomes": dict(outcomes),
        "nonfinite_observations": bad_obs,
        "nonfinite_rewards": bad_reward,
        "warnings": warning_summary(caught),
        **memory_summary(samples),
    }


def soak_train(n_steps: int, density: float, seed: int, n_samples: int, buffer_size: int, learning_starts: int) -> dict[str, Any]:
    """D3QN for ``n_steps`` steps after a warm-up that fills the replay buffer; memory measured after the warm-up."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecCheckNan

    from sb3_uam.d3qn import D3QN

    warmup = buffer_size + learning_starts  # until the buffer has wrapped, its pages are still being touched
    every = max(n_steps // max(n_samples - 1, 1), 1)

    class Watch(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.samples: list[tuple[int, float]] = []
            self.bad_losses = 0
            self.losses = 0
            self.start_time: float | None = None

        def _on_step(self) -> bool:
            step = self.num_timesteps - warmup
            if step >= 0 and step % every == 0:
                if step == 0:
                    self.start_time = time.perf_counter()
                sample_rss(step, self.samples)
            return True

        def _on_rollout_end(self) -> None:
            loss = self.model.logger.name_to_value.get("train/loss")
            if loss is not None:
                self.losses += 1
                self.bad_losses += int(not math.isfinite(loss))

    env = VecCheckNan(make_vec_env("UAM-v0", n_envs=1, seed=seed, env_kwargs={"density": density}), raise_exception=False)
    model = D3QN(
        "MultiInputPolicy",
        env,
        buffer_size=buffer_size,
        learning_starts=learning_starts,
        batch_size=64,
        train_freq=4,
        target_update_interval=2000,
        exploration_fraction=0.2,
        policy_kwargs={"net_arch": [128, 128]},
        seed=seed,
        device="cpu",
    )
    watch = Watch()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.learn(warmup + n_steps, callback=watch)
        if watch.samples[-1][0] != model.num_timesteps - warmup:
            sample_rss(model.num_timesteps - warmup, watch.samples)
    elapsed = time.perf_counter() - watch.start_time
    nonfinite_params = sum(int(not torch.isfinite(p).all()) for p in model.policy.parameters())
    episodes = [e for e in model.ep_info_buffer]
    env.close()
    return {
        "steps": n_steps,
        "warmup_steps": warmup,
        "density": density,
        "buffer_size": buffer_size,
        "steps_per_second": round(n_steps / elapsed, 1),
        "num_timesteps": int(model.num_timesteps),
        "gradient_updates": int(model._n_updates),
        "losses_checked": watch.losses,
        "nonfinite_losses": watch.bad_losses,
        "nonfinite_parameter_tensors": nonfinite_params,
        "last_100_episode_mean_reward": round(float(np.mean([e["r"] for e in episodes])), 1) if episodes else None,
        "warnings": warning_summary(caught),
        **memory_summary(watch.samples),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-steps", type=int, default=1_000_000)
    parser.add_argument("--env-warmup", type=int, default=5_000, help="env steps before the memory baseline")
    parser.add_argument("--train-steps", type=int, default=200_000, help="D3QN steps after the buffer is full (0: skip)")
    parser.add_argument("--buffer-size", type=int, default=10_000)
    parser.add_argument("--learning-starts", type=int, default=1_000)
    parser.add_argument("--density", type=float, default=80.0)
    parser.add_argument("--samples", type=int, default=11, help="RSS samples per phase")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--max-growth-mb", type=float, default=5.0, help="exit 1 when a phase's RSS grows more than this")
    parser.add_argument("--json", type=str, default=None)
    args = parser.parse_args()

    import torch

    torch.set_num_threads(args.threads)
    started = time.perf_counter()
    report: dict[str, Any] = {
        "command": " ".join(["python", *sys.argv]),
        "python": platform.python_version(),
        "machine": f"{platform.machine()} {platform.system()}, {os.cpu_count()} cpus",
        "torch_threads": args.threads,
        "rss_at_launch_mb": round(rss_mb(), 1),
    }
    if args.env_steps:
        report["env"] = soak_env(args.env_steps, args.density, args.seed, args.samples, args.env_warmup)
    if args.train_steps:
        report["train"] = soak_train(
            args.train_steps, args.density, args.seed, args.samples, args.buffer_size, args.learning_starts
        )
    report["wall_s"] = round(time.perf_counter() - started, 1)
    phases = [report[p] for p in ("env", "train") if p in report]
    report["ok"] = all(
        p["rss_growth_mb"] <= args.max_growth_mb
        and not p["warnings"]
        and p.get("nonfinite_observations", 0) == p.get("nonfinite_rewards", 0) == 0
        and p.get("nonfinite_losses", 0) == p.get("nonfinite_parameter_tensors", 0) == 0
        for p in phases
    )
    text = json.dumps(report, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    sys.exit(0 if report["ok"] else 1)


if __name__ == "__main__":
    main()
