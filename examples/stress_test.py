"""Density and speed stress test (the paper's Table 8): the 80/km^2 agents flown across conditions.

Densities 20..120 targets/km^2 and target top speeds 5, 10, 15 m/s (the UAV keeps its 10 m/s, so the agents'
state geometry stays the one they were trained with); every agent was trained at 80/km^2 and 10 m/s only.
``--n`` flight tests per cell (seeds 0..n-1). Writes ``docs/results/stress.json``, ``docs/img/stress_density.png``
and the section ``stress`` of ``docs/results.md``.

    python examples/stress_test.py --n 200 --workers 2
"""

from __future__ import annotations

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sb3_uam.evaluation import run_flights, summarise  # noqa: E402
from sb3_uam.evaluation.stats import format_rate  # noqa: E402
from sb3_uam.experiments import REPO_ROOT, RUNS_DIR, policy_identity, save_json, trained_agents, write_section  # noqa: E402

DENSITIES = (20, 40, 60, 80, 100, 120)
SPEEDS = (5, 10, 15)
CELLS = RUNS_DIR / "results" / "stress_cells.json"  # every flown cell, kept as the run goes (reruns and resumes reuse)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--agents", nargs="*", default=["glppm-fused", "d3qn-baseline"])
    parser.add_argument("--baselines", nargs="*", default=["cv-planner", "planner:glppm", "planner:imm", "oracle", "straight"])
    parser.add_argument("--densities", nargs="*", type=float, default=DENSITIES)
    parser.add_argument("--speeds", nargs="*", type=float, default=SPEEDS)
    args = parser.parse_args(argv)
    policies = {**trained_agents(args.agents), **{b: b for b in args.baselines}}
    identities = {name: policy_identity(spec) for name, spec in policies.items()}
    results: dict[str, dict[str, dict]] = {name: {} for name in policies}
    cache = json.loads(CELLS.read_text()) if CELLS.is_file() else {}
    out = REPO_ROOT / "docs" / "results" / "stress.json"
    earlier = json.loads(out.read_text()) if out.is_file() else {}
    if earlier.get("n") != args.n or earlier.get("seed") != args.seed:
        earlier = {"results": {}}
    for name, spec in policies.items():
        for speed in args.speeds:
            for density in args.densities:
                env_kwargs = {"density": density, "target_max_speed": speed, "uav_max_speed": 10.0}
                identity = identities[name]
                key = f"{name}|{identity}|{density:g}@{speed:g}|n={args.n}|seed={args.seed}"
                same_policy = earlier.get("identities", {}).get(name, identity) == identity  # (older files lack it)
                if key not in cache and same_policy and f"{density:g}@{speed:g}" in earlier["results"].get(name, {}):
                    cache[key] = earlier["results"][name][f"{density:g}@{speed:g}"]  # the published run's cell
                if key not in cache:
                    records = run_flights(spec, args.n, args.seed, env_kwargs, workers=args.workers, progress=False)
                    cache[key] = summarise(records)
                    save_json(CELLS, cache)
                summary = cache[key]
                results[name][f"{density:g}@{speed:g}"] = summary
                print(f"{name} density {density:g} target speed {speed:g}: success {summary['success_rate']:.3f}", flush=True)
    figure, axes = plt.subplots(1, len(args.speeds), figsize=(4 * len(args.speeds), 3.6), sharey=True, layout="constrained")
    for ax, speed in zip(list(axes) if len(args.speeds) > 1 else [axes], args.speeds, strict=True):
        for name in policies:
            rates = [results[name][f"{d:g}@{speed:g}"] for d in args.densities]
            ax.errorbar(
                args.densities,
                [r["success_rate"] for r in rates],
                yerr=[
                    [r["success_rate"] - r["success_ci95"][0] for r in rates],
                    [r["success_ci95"][1] - r["success_rate"] for r in rates],
                ],
                marker="o",
                capsize=3,
                label=name,
            )
        ax.set_title(f"target top speed {speed:g} m/s")
        ax.set_xlabel("targets per km^2")
        ax.grid(alpha=0.3)
    (axes[0] if len(args.speeds) > 1 else axes).set_ylabel(f"success rate ({args.n} flights, 95% CI)")
    (axes[0] if len(args.speeds) > 1 else axes).legend(fontsize=8)
    image = REPO_ROOT / "docs" / "img" / "stress_density.png"
    figure.savefig(image, dpi=110)
    (REPO_ROOT / "docs" / "results").mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "n": args.n,
                "seed": args.seed,
                "policies": policies,
                "identities": identities,
                "results": results,
            },
            indent=2,
        )
    )
    command = f"python examples/stress_test.py --n {args.n} --seed {args.seed} --workers {args.workers}"
    header = "| policy | target speed (m/s) | " + " | ".join(f"{d:g}/km^2" for d in args.densities) + " |"
    rows = [header, "|" + "---|" * (2 + len(args.densities))]
    for name in policies:
        for speed in args.speeds:
            cells = []
            for d in args.densities:
                s = results[name][f"{d:g}@{speed:g}"]
                cells.append(format_rate(s))
            rows.append(f"| {name} | {speed:g} | " + " | ".join(cells) + " |")
    text = (
        "## Density and speed stress test (Table 8)\n\n"
        f"{args.n} flight tests per cell (seeds {args.seed}..{args.seed + args.n - 1}); success rate [95% Wilson CI]. "
        "Every learned agent was trained at 80 targets/km^2 with a 10 m/s top speed and is tested across the conditions "
        "(not retrained); the speed varies the targets' top speed, the UAV keeps 10 m/s. "
        f"Produced by `{command}`.\n\n" + "\n".join(rows) + "\n\n![success rate against density](img/stress_density.png)\n"
    )
    write_section("stress", text)
    return results


if __name__ == "__main__":
    main()
