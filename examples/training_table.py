"""The training table of ``docs/results.md``: each shipped or trained agent's budget and validation, from its card.

python examples/training_table.py
"""

from __future__ import annotations

import json

from sb3_uam.agents import AGENTS
from sb3_uam.experiments import RUNS_DIR, write_section
from sb3_uam.pretrained import PRETRAINED_DIR


def main() -> None:
    lines = [
        "## Training (budget, seeds, selection)",
        "",
        "D3QN, 4 environments, training seed 1000000 unless the table says otherwise, validation every 50k steps on validation flights from seed 500000 "
        "(the best kept). Wall time is on the shared 2-core CPU, with other jobs running; a run continued from a "
        "checkpoint adds its wall time to the first run's where the card records it. Produced by "
        "`python examples/train_agents.py NAME --timesteps N` and `python examples/training_table.py`.",
        "",
        "| agent | state | forecaster | training seed | steps trained | wall time (min) | selected at | validation success (flights) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in AGENTS:
        path = PRETRAINED_DIR / f"{name}.json"
        card_path = path if path.is_file() else RUNS_DIR / name / "card.json"
        if not card_path.is_file():
            lines.append(f"| {name} | {AGENTS[name].state} | {AGENTS[name].forecaster} | - | not trained (budget) | - | - | - |")
            continue
        card = json.loads(card_path.read_text())
        selected = card.get("selected_at_timesteps", "-")
        wall_s = card["wall_s_this_run"] + card.get("wall_s_earlier_runs", 0.0)
        steps = f"{card['timesteps']}"
        if card.get("resumed_from_timesteps"):
            steps += f" (continued from {card['resumed_from_timesteps']})"
        lines.append(
            f"| {name} | {card['state']} | {card['forecaster']} | {card['training_seed']} | {steps} | {wall_s / 60:.0f} "
            f"| {selected} | {card['validation']['best_success']:.2f} ({card['validation']['flights']}) |"
        )
    write_section("training", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
