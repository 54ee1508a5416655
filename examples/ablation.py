"""The paper's Tables 4, 5 and 6 on UAM-v0: trained agents beside the straight, planner and oracle baselines.

1000 flight tests per row (seeds 0..999) at 80 targets/km^2, max speed 10 m/s, ``sense_boundary`` on (the default).
Every forecaster is judged twice: inside the RL state (``NAME-fused``) and inside the planner (``planner:NAME``).
Writes ``docs/results/ablation.json`` and the section ``ablation`` of ``docs/results.md``.

    python examples/ablation.py --n 1000 --workers 2
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from sb3_uam.agents import AGENTS
from sb3_uam.evaluation import format_table, run_flights, summarise
from sb3_uam.experiments import REPO_ROOT, RUNS_DIR, policy_identity, save_json, trained_agents, write_section

TABLES = {
    "Table 6 (ablation)": ["d3qn-baseline", "glppm-forecast", "glppm-fused"],
    "Table 4 (predictor architectures)": ["glppm-fused", "series2-fused", "parallel-fused", "lstm-fused", "mamba-fused"],
    "Table 5 (predictors)": ["glppm-fused", "gru-fused", "imm-fused", "cv-fused"],
}
# the planner with each table's forecasters, so every forecaster is judged inside the state and inside the planner
PLANNERS = {
    "Table 6 (ablation)": ["cv-planner", "planner:glppm"],
    "Table 4 (predictor architectures)": ["planner:glppm", "planner:series2", "planner:parallel", "planner:lstm", "planner:mamba"],
    "Table 5 (predictors)": ["planner:glppm", "planner:gru", "planner:imm", "cv-planner"],
}
BASELINES = ["straight", *dict.fromkeys(p for planners in PLANNERS.values() for p in planners), "oracle"]
FLIGHTS = RUNS_DIR / "results" / "ablation_flights.json"  # every flight's record, for the significance test


def baseline_rows(n: int, seed: int) -> dict[str, dict]:
    """Baseline rows at 80/km^2 that ``calibrate_baselines.py`` or ``planner_forecasters.py`` flew on the same seeds."""
    rows: dict[str, dict] = {}
    calibration = REPO_ROOT / "docs" / "results" / "calibration.json"
    if calibration.is_file():
        data = json.loads(calibration.read_text())
        if data.get("n") == n and data.get("seed") == seed:
            rows.update({k: {**v, "policy": k, "from": str(calibration.name)} for k, v in data["results"]["80"].items()})
    planners = REPO_ROOT / "docs" / "results" / "planner_forecasters.json"
    if planners.is_file():
        for k, v in json.loads(planners.read_text())["results"].get("80", {}).items():
            if v.get("n") == n and v.get("seed") == seed:
                rows.setdefault(k, {**v, "policy": k, "from": str(planners.name)})
    return rows


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--baselines", nargs="*", default=BASELINES)
    parser.add_argument("--reuse", action="store_true", help="reuse rows of the same n and seed from an earlier run's JSON")
    args = parser.parse_args(argv)
    agents = trained_agents()
    missing = [name for name in AGENTS if name not in agents]
    summaries: dict[str, dict] = {}
    out = REPO_ROOT / "docs" / "results" / "ablation.json"
    earlier = json.loads(out.read_text()) if args.reuse and out.is_file() else {}
    if earlier.get("n") != args.n or earlier.get("seed") != args.seed:
        earlier = {}
    stored = json.loads(FLIGHTS.read_text()) if earlier and FLIGHTS.is_file() else {}
    flights, identities = stored.get("outcomes", {}), stored.get("identities", {})
    flown_elsewhere = baseline_rows(args.n, args.seed)
    for name in [*agents, *args.baselines]:
        policy = agents.get(name, name)
        identity = policy_identity(policy)
        row = earlier.get("policies", {}).get(name, {})
        # rows of older files carry only the policy spec, not the model file's identity
        if row and (row["identity"] == identity if "identity" in row else row.get("policy") == policy):
            summaries[name] = {**row, "identity": identity}
            identities.setdefault(name, identity)
            continue
        if name in flown_elsewhere:  # the same seeds and airspace, flown by the calibration or the planner study
            summaries[name] = flown_elsewhere[name]
            continue
        start = time.time()
        try:
            records = run_flights(policy, args.n, args.seed, {}, workers=args.workers)
        except ValueError as error:  # e.g. a planner whose forecaster has no weights shipped
            print(f"skipping {name}: {error}", file=sys.stderr)
            continue
        flights[name] = [r.outcome for r in records]
        summaries[name] = summarise(records)
        summaries[name]["wall_s"] = time.time() - start
        summaries[name]["policy"] = policy
        summaries[name]["identity"] = identity
        identities[name] = identity
        save_json(FLIGHTS, {"n": args.n, "seed": args.seed, "outcomes": flights, "identities": identities})
    command = f"python examples/ablation.py --n {args.n} --seed {args.seed} --workers {args.workers}"
    lines = [
        "## Ablation and predictor comparison (Tables 4, 5, 6)",
        "",
        f"{args.n} flight tests per row, seeds {args.seed}..{args.seed + args.n - 1}, 80 targets/km^2, max speed 10 m/s, "
        f"`sense_boundary` on. Produced by `{command}`. Agents not trained yet: {', '.join(missing) or 'none'}.",
    ]
    for title, names in TABLES.items():
        table_baselines = ["straight", *PLANNERS[title], "oracle"]
        rows = {n: summaries[n] for n in names if n in summaries}
        rows.update({b: summaries[b] for b in table_baselines if b in summaries and b in args.baselines})
        lines += ["", f"### {title}", "", format_table(rows)]
    write_section("ablation", "\n".join(lines))
    out.parent.mkdir(parents=True, exist_ok=True)
    result = {"n": args.n, "seed": args.seed, "missing_agents": missing, "policies": summaries}
    out.write_text(json.dumps(result, indent=2))
    print("\n".join(lines))
    return result


if __name__ == "__main__":
    main()
