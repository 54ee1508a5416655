"""Environment steps per second of ``D3QN`` learning on ``UAM-v0``: current sector state beside the fused one.

Two agents with the same hyperparameters (by default the shipped agents' own: 4 envs and the ``UAM-v0`` entry of
``sb3_uam/hyperparams/d3qn.yml``) learn alternately, round by round, in one process (so a noisy machine
slows both alike): one with :class:`~sb3_uam.features.FusedSectorExtractor` in the ``current`` state (no forecast),
one in the ``fused`` state with the frozen GLPPM (forecast once per vectorised step by
:class:`~sb3_uam.features.ForecastSectorsVecEnv`, reused from the replay buffer by the training batches).
The wrapper runs GLPPM through :class:`~sb3_uam.prediction.inference.GLPPMRunner` (its fast CPU path, equal to the
module to float32 rounding); the JSON's ``forecaster_path`` names the runner used. Without shipped GLPPM weights the
best available learned forecaster stands in, and failing that an untrained GLPPM of the shipped architecture (its
cost is the same; its forecasts are not); the JSON says which.

    python benchmarks/train_throughput.py --json out.json
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
import torch
import yaml

from sb3_uam.d3qn import D3QN
from sb3_uam.features import fused_policy_kwargs, make_uam_vec_env
from sb3_uam.zoo.config import config_path

# stand-ins for GLPPM when its weights are not shipped, closest architecture first
FALLBACK_ORDER = ("glppm", "series2", "parallel", "lstm", "gru", "mamba")


def benchmark_forecaster(choice: str = "auto") -> tuple[torch.nn.Module, str]:
    """The frozen GLPPM, or the best available stand-in, and a note saying which it is.

    ``choice``: ``"auto"`` (GLPPM, else the first shipped of :data:`FALLBACK_ORDER`, else an untrained GLPPM),
    a learned forecaster's name (shipped weights), or ``"untrained-glppm"``.
    """
    from sb3_uam.prediction import load_forecaster
    from sb3_uam.prediction.loading import WEIGHTS_DIR

    if choice not in ("auto", "untrained-glppm"):
        return load_forecaster(choice), f"{choice} (shipped weights, chosen with --forecaster)"
    for name in FALLBACK_ORDER if choice == "auto" else ():
        if (WEIGHTS_DIR / f"{name}.pt").exists():
            note = "glppm (shipped weights)" if name == "glppm" else f"{name} (shipped weights; glppm weights not shipped)"
            return load_forecaster(name), note
    from sb3_uam.prediction import ForecastSpec
    from sb3_uam.prediction.models import build_learned

    model = build_learned("glppm", ForecastSpec()).eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model, "glppm architecture, untrained (same cost per call as the trained one)"


def shipped_hyperparameters() -> dict[str, Any]:
    """The D3QN values of the ``UAM-v0`` entry of ``sb3_uam/hyperparams/d3qn.yml``: what the shipped agents trained with."""
    entry = yaml.safe_load(config_path("d3qn").read_text())["UAM-v0"]
    keys = ("batch_size", "buffer_size", "learning_starts", "train_freq", "gradient_steps", "target_update_interval")
    return {key: int(entry[key]) for key in keys}


def make_agent(state: str, forecaster: Any, args: argparse.Namespace, seed: int) -> D3QN:
    env = make_uam_vec_env(args.n_envs, forecaster=forecaster if state != "current" else "none", seed=seed)
    return D3QN(
        "MultiInputPolicy",
        env,
        policy_kwargs=fused_policy_kwargs(forecaster=forecaster, state=state),
        learning_starts=args.learning_starts,
        train_freq=args.train_freq,
        batch_size=args.batch_size,
        buffer_size=args.buffer_size,
        gradient_steps=args.gradient_steps,
        target_update_interval=args.target_update_interval,
        seed=seed,
        device="cpu",
    )


def timed_learn(model: D3QN, steps: int) -> float:
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=2000, help="environment steps per round and agent")
    parser.add_argument("--n-envs", type=int, default=4, help="as the shipped agents (examples/train_agents.py)")
    shipped = shipped_hyperparameters()
    for key, value in shipped.items():  # defaults: the shipped training values; each can be overridden
        parser.add_argument(f"--{key.replace('_', '-')}", type=int, default=value, help=f"default {value} (d3qn.yml)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--forecaster", type=str, default="auto", help="auto, a learned forecaster name, or untrained-glppm")
    parser.add_argument("--json", type=str, default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    forecaster, note = benchmark_forecaster(args.forecaster)
    agents = {"current": make_agent("current", forecaster, args, 0), "fused": make_agent("fused", forecaster, args, 0)}
    for model in agents.values():  # past learning_starts (and the kernels compiled) before timing
        model.learn(args.learning_starts + 4 * args.n_envs * args.train_freq)
    rates: dict[str, list[float]] = {name: [] for name in agents}
    for r in range(args.rounds):
        order = list(agents) if r % 2 == 0 else list(agents)[::-1]
        for name in order:
            rates[name].append(timed_learn(agents[name], args.steps))
    current, fused = np.array(rates["current"]), np.array(rates["fused"])
    runner = getattr(agents["fused"].get_env(), "_runner", None)
    result = {
        "current_steps_per_s": float(np.median(current)),
        "fused_glppm_steps_per_s": float(np.median(fused)),
        "ratio": float(np.median(fused / current)),
        "forecaster": note,
        "forecaster_path": type(runner).__name__ if runner is not None else "module",
        "rounds": args.rounds,
        "steps_per_round": args.steps,
        "n_envs": args.n_envs,
        "train_freq": args.train_freq,
        "batch_size": args.batch_size,
        "learning_starts": args.learning_starts,
        "buffer_size": args.buffer_size,
        "gradient_steps": args.gradient_steps,
        "target_update_interval": args.target_update_interval,
        "torch_threads": args.threads,
        "current_rounds": [round(x, 1) for x in current],
        "fused_rounds": [round(x, 1) for x in fused],
    }
    print(json.dumps(result, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
