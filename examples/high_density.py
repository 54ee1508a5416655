"""The paper's 120 targets/km^2 goal on 1000 flights: the 80/km^2 agents flown in the denser airspace.

The stress test (``examples/stress_test.py``) sweeps densities and speeds with a few flights per cell; this script
gives the one condition the paper quotes (120 targets/km^2, 10 m/s, its method at 88.1%) full-size rows: 1000
flight tests (seeds 0..999) per agent, with the planner rows that ``examples/planner_forecasters.py`` flew on the same
seeds beside them. No agent is retrained for the density. Rows accumulate in ``docs/results/high_density.json``
(keyed by the model file, so a retrained agent is flown again); writes the section ``high_density`` of
``docs/results.md``.

    python examples/high_density.py --agents glppm-fused d3qn-baseline gru-fused
"""

from __future__ import annotations

import argparse
import json
import time

from sb3_uam.evaluation import format_table, run_flights, summarise
from sb3_uam.experiments import REPO_ROOT, policy_identity, save_json, trained_agents, write_section

RESULTS = REPO_ROOT / "docs" / "results" / "high_density.json"
PLANNERS = REPO_ROOT / "docs" / "results" / "planner_forecasters.json"


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", nargs="*", default=["glppm-fused", "d3qn-baseline"])
    parser.add_argument("--density", type=float, default=120.0)
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    stored = json.loads(RESULTS.read_text()) if RESULTS.is_file() else {}
    same_run = (stored.get("density"), stored.get("n"), stored.get("seed")) == (args.density, args.n, args.seed)
    rows: dict[str, dict] = stored.get("rows", {}) if same_run else {}
    for name, spec in trained_agents(args.agents).items():
        identity = policy_identity(spec)
        if rows.get(name, {}).get("identity") == identity:
            continue
        start = time.time()
        records = run_flights(spec, args.n, args.seed, {"density": args.density}, workers=args.workers)
        rows[name] = {**summarise(records), "policy": spec, "identity": identity, "wall_s": time.time() - start}
        save_json(RESULTS, {"density": args.density, "n": args.n, "seed": args.seed, "rows": rows}, indent=2)
    planners = json.loads(PLANNERS.read_text())["results"].get(f"{args.density:g}", {}) if PLANNERS.is_file() else {}
    table = {**rows, **{k: v for k, v in planners.items() if v.get("n") == args.n and v.get("seed") == args.seed}}
    command = f"python examples/high_density.py --agents {' '.join(rows)} --n {args.n} --seed {args.seed}"
    text = (
        f"## {args.density:g} targets/km^2 on {args.n} flights (the paper's 88.1% condition)\n\n"
        f"{args.n} flight tests per row (seeds {args.seed}..{args.seed + args.n - 1}), {args.density:g} targets/km^2, "
        "max speed 10 m/s; the agents were trained at 80/km^2 and are not retrained; the planner rows come from "
        f"`examples/planner_forecasters.py` on the same seeds. Produced by `{command}`.\n\n" + format_table(table) + "\n"
    )
    write_section("high_density", text)
    print(text)
    return table


if __name__ == "__main__":
    main()
