"""Train the paper's agents (``sb3_uam.agents.AGENTS``) with D3QN, checkpointed and resumable, selected on validation seeds.

Hyperparameters are the ``UAM-v0`` entry of ``hyperparams/d3qn.yml`` (the same the rl-zoo3 CLI uses); the state and
forecaster come from the agent's spec. Training draws its own seed stream (``--seed``, default 1_000_000); every
``--eval-freq`` steps the agent flies ``--val-flights`` flight tests on validation seeds from 500000 and the best one
is kept as ``runs/NAME/best_model.zip``. Killed runs resume from ``runs/NAME/checkpoints`` when started again.

    python examples/train_agents.py d3qn-baseline glppm-fused --timesteps 600000
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import torch
import yaml

from sb3_uam.agents import AGENTS
from sb3_uam.checkpointing import list_checkpoints, train_resumable
from sb3_uam.d3qn import D3QN
from sb3_uam.evaluation import ValidationCallback
from sb3_uam.experiments import REPO_ROOT, RUNS_DIR
from sb3_uam.features import fused_policy_kwargs, make_uam_vec_env

NUMERIC_KEYS = (
    "learning_rate",
    "buffer_size",
    "learning_starts",
    "batch_size",
    "gamma",
    "target_update_interval",
    "train_freq",
    "gradient_steps",
    "exploration_fraction",
    "exploration_final_eps",
)


def zoo_hyperparameters() -> dict[str, Any]:
    """The numeric D3QN hyperparameters of the ``UAM-v0`` entry of ``hyperparams/d3qn.yml``."""
    entry = yaml.safe_load((REPO_ROOT / "hyperparams" / "d3qn.yml").read_text())["UAM-v0"]
    return {key: entry[key] for key in NUMERIC_KEYS if key in entry}


def train(
    name: str,
    timesteps: int,
    seed: int,
    n_envs: int,
    eval_freq: int,
    val_flights: int,
    reward_scale: float,
    run_name: str | None = None,
) -> dict:
    spec = AGENTS[name]
    folder = RUNS_DIR / (run_name or name)
    folder.mkdir(parents=True, exist_ok=True)
    env_kwargs = {**spec.env_kwargs, "reward_scale": reward_scale}
    hyper = zoo_hyperparameters()
    forecaster = None if spec.state == "current" else spec.forecaster

    def make_model() -> D3QN:
        venv = make_uam_vec_env(n_envs, forecaster=forecaster, env_kwargs=env_kwargs, seed=seed)
        policy_kwargs = fused_policy_kwargs(forecaster=spec.forecaster, state=spec.state, net_arch=[256, 256])
        return D3QN("MultiInputPolicy", venv, policy_kwargs=policy_kwargs, seed=seed, verbose=0, **hyper)

    validation = ValidationCallback(
        eval_freq,
        val_flights,
        env_kwargs=spec.env_kwargs,
        best_model_path=str(folder / "best_model"),
        log_path=str(folder / "validation.jsonl"),
        verbose=1,
    )
    earlier = list_checkpoints(folder / "checkpoints")
    resumed_from = earlier[-1].num_timesteps if earlier else 0
    start = time.time()
    model = train_resumable(make_model, timesteps, folder / "checkpoints", save_freq=eval_freq, callback=validation, progress_bar=True)
    if validation.best_success < 0:  # too short to validate: keep the final model
        validation.validate()
    card = {
        "name": name,
        "algo": "d3qn",
        "state": spec.state,
        "forecaster": spec.forecaster,
        "reward_forecaster": spec.reward_forecaster,
        "env_kwargs": env_kwargs,
        "hyperparameters": {**hyper, "n_envs": n_envs, "net_arch": [256, 256]},
        "timesteps": int(model.num_timesteps),
        "training_seed": seed,
        "validation": {"seeds_from": validation.seed, "flights": val_flights, "every": eval_freq, "best_success": validation.best_success},
        "wall_s_this_run": time.time() - start,
        "resumed_from_timesteps": resumed_from,
        "torch_threads": torch.get_num_threads(),
    }
    (folder / "card.json").write_text(json.dumps(card, indent=2))
    return card


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("agents", nargs="+", choices=list(AGENTS))
    parser.add_argument("--timesteps", type=int, default=600_000)
    parser.add_argument("--seed", type=int, default=1_000_000)
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--eval-freq", type=int, default=50_000)
    parser.add_argument("--val-flights", type=int, default=50)
    parser.add_argument("--reward-scale", type=float, default=0.01, help="learning scale of the paper-unit reward")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--run-name",
        default=None,
        help="folder under runs/ (default: the agent's name); put a checkpoint in its checkpoints/ to continue a run",
    )
    args = parser.parse_args()
    if args.run_name and len(args.agents) > 1:
        parser.error("--run-name takes a single agent")
    torch.set_num_threads(args.threads)
    for name in args.agents:
        card = train(
            name, args.timesteps, args.seed, args.n_envs, args.eval_freq, args.val_flights, args.reward_scale, args.run_name
        )
        print(json.dumps(card, indent=2))


if __name__ == "__main__":
    main()
