"""The paper's goals checked against the result files, and the runs that explain a missed one.

Reads ``docs/results/ablation.json`` (80/km^2), ``docs/results/high_density.json`` (120/km^2) and
``docs/results/significance.json``; the investigation rows (other training seeds and budgets of the method, each a
flight test with its own command) are collected from ``runs/`` into ``docs/results/investigation_glppm_fused.json``
when present there, and read from that file otherwise. Writes the section ``goals`` of ``docs/results.md``.

    python examples/goals.py
"""

from __future__ import annotations

import json

from sb3_uam.evaluation.stats import format_rate as pct
from sb3_uam.experiments import REPO_ROOT, RUNS_DIR, write_section

RESULTS = REPO_ROOT / "docs" / "results"
INVESTIGATION = RESULTS / "investigation_glppm_fused.json"
# (label, flight-test JSON under runs/, the command that wrote it)
RUNS = [
    (
        "training seed 1000000, 400k steps, selected at 400k (shipped in session 1) -- validation",
        "val500-seed1.json",
        "python -m sb3_uam.evaluate pretrained:glppm-fused --n 500 --seed 500000  # (before the switch)",
    ),
    (
        "training seed 1000000, 400k steps, selected at 400k (shipped in session 1) -- test",
        "glppm-fused-seed1-test.json",
        "python examples/ablation.py --n 1000  # (session 1, the row it wrote for glppm-fused)",
    ),
    (
        "training seed 1000001, 300k steps, selected at 100k (shipped now) -- validation",
        "val500-seed2.json",
        "python -m sb3_uam.evaluate runs/glppm-fused-seed2/best_model.zip --n 500 --seed 500000",
    ),
    (
        "training seed 1000001, 300k steps, selected at 100k (shipped now) -- test",
        "glppm-fused-seed2-test.json",
        "python -m sb3_uam.evaluate runs/glppm-fused-seed2/best_model.zip --n 1000 --seed 0",
    ),
    (
        "training seed 1000000 continued 400k -> 800k (empty replay buffer), selected at 600k on 200 flights -- test",
        "glppm-fused-long-test.json",
        "python examples/train_agents.py glppm-fused --timesteps 800000 --val-flights 200 --run-name glppm-fused-long; "
        "python -m sb3_uam.evaluate runs/glppm-fused-long/best_model.zip --n 1000 --seed 0",
    ),
]


def investigation_rows() -> list[dict]:
    found = [(label, RUNS_DIR / file, command) for label, file, command in RUNS if (RUNS_DIR / file).is_file()]
    if len(found) == len(RUNS):
        rows = [{"run": label, "command": command, **json.loads(path.read_text())} for label, path, command in found]
        INVESTIGATION.write_text(json.dumps(rows, indent=2))
        return rows
    return json.loads(INVESTIGATION.read_text()) if INVESTIGATION.is_file() else []


def main() -> None:
    ablation = json.loads((RESULTS / "ablation.json").read_text())["policies"]
    dense = json.loads((RESULTS / "high_density.json").read_text())["rows"]
    planners = json.loads((RESULTS / "planner_forecasters.json").read_text())["results"]
    significance = json.loads((RESULTS / "significance.json").read_text())
    method, planner = ablation["glppm-fused"], ablation["cv-planner"]
    dense_method = dense["glppm-fused"]
    goals = [
        ("glppm-fused at 80/km^2 >= 95% (paper 94.7%)", pct(method), method["success_rate"] >= 0.95),
        (
            "glppm-fused at 80/km^2 above cv-planner",
            f"{pct(method)} vs {pct(planner)}",
            method["success_ci95"][0] > planner["success_ci95"][1],
        ),
        ("glppm-fused at 120/km^2 >= 88.1% (paper)", pct(dense_method), dense_method["success_rate"] >= 0.881),
        (
            "glppm-fused beats d3qn-baseline, p < 0.05",
            f"mean {significance['mean_success']['glppm-fused']:.4f} vs {significance['mean_success']['d3qn-baseline']:.4f}, "
            f"U = {significance['U']:.1f}, p = {significance['p_value']:.2g} ({significance['samples']} x "
            f"{significance['flights_per_sample']} flights)",
            significance["p_value"] < 0.05
            and significance["mean_success"]["glppm-fused"] > significance["mean_success"]["d3qn-baseline"],
        ),
    ]
    lines = [
        "## Goals (issue 6) and what explains the misses",
        "",
        "Produced by `python examples/goals.py` from the result files above (1000 flights per rate, seeds 0..999, 95% "
        "Wilson intervals; 'above' means the intervals do not overlap).",
        "",
        "| goal | measured | met |",
        "|---|---|---|",
        *[f"| {goal} | {measured} | {'yes' if met else '**no**'} |" for goal, measured, met in goals],
    ]
    rows = investigation_rows()
    if rows:
        lines += [
            "",
            "Runs of the method itself (validation = seeds 500000.., test = seeds 0..; each row's command is in "
            "`docs/results/investigation_glppm_fused.json`):",
            "",
            "| run | flights | success [95% CI] | timeout | path ratio |",
            "|---|---|---|---|---|",
            *[f"| {r['run']} | {r['n']} | {pct(r)} | {100 * r['timeout_rate']:.1f}% | {r['path_ratio']:.3f} |" for r in rows],
        ]
    cv120 = planners.get("120", {}).get("planner:cv")
    if cv120:
        lines += ["", f"At 120/km^2 the constant-velocity planner reaches {pct(cv120)} on the same seeds."]
    write_section("goals", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
