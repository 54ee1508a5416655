"""Copy trained agents into the package (``sb3_uam/pretrained/NAME.zip`` + ``NAME.json``), small and self-contained.

Takes ``runs/NAME/best_model.zip`` (selected on validation seeds), drops the optimizer's moment estimates (a shipped
agent flies; it does not resume training: resumable checkpoints live in ``runs/NAME/checkpoints``), and writes the
card: training budget, seeds, validation history.

    python examples/ship_agents.py d3qn-baseline glppm-fused
"""

from __future__ import annotations

import argparse
import json

from sb3_uam.evaluation import load_model
from sb3_uam.experiments import RUNS_DIR
from sb3_uam.pretrained import PRETRAINED_DIR


def ship(name: str, run_name: str | None = None) -> dict:
    folder = RUNS_DIR / (run_name or name)
    model = load_model(str(folder / "best_model.zip"))
    policy = model.policy
    # a fresh optimizer over what DQN optimises (the online Q-network): no moment estimates to ship
    policy.optimizer = policy.optimizer_class(policy.q_net.parameters(), lr=model.lr_schedule(1), **policy.optimizer_kwargs)
    target = PRETRAINED_DIR / f"{name}.zip"
    model.save(target, exclude=["replay_buffer"])
    card = json.loads((folder / "card.json").read_text())
    history = [json.loads(line) for line in (folder / "validation.jsonl").read_text().splitlines() if line.strip()]
    best = max(history, key=lambda entry: entry["success_rate"])
    card.update(
        selected_at_timesteps=best["timesteps"],
        validation_history=[
            {"timesteps": h["timesteps"], "success_rate": h["success_rate"], "collision_rate": h["collision_rate"]} for h in history
        ],
        note="selected on validation seeds from 500000; reported results use seeds from 0 (docs/results.md)",
    )
    (PRETRAINED_DIR / f"{name}.json").write_text(json.dumps(card, indent=2))
    return {"name": name, "bytes": target.stat().st_size, "selected_at": best["timesteps"], "validation_success": best["success_rate"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("agents", nargs="+")
    parser.add_argument("--run-name", default=None, help="the run folder under runs/ (default: the agent's name)")
    args = parser.parse_args()
    if args.run_name and len(args.agents) > 1:
        parser.error("--run-name takes a single agent")
    for name in args.agents:
        print(json.dumps(ship(name, args.run_name)))


if __name__ == "__main__":
    main()
