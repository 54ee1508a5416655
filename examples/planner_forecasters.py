"""The sampling planner with each forecaster: is a better forecast worth anything to a classical planner?

1000 flight tests per row (seeds 0..999) at 80 and 120 targets/km^2 for ``planner:cv`` (= ``cv-planner``),
``planner:glppm``, ``planner:imm`` (any other names with ``--forecasters``) and ``oracle`` (the same planner fed
the simulator's true future). Writes ``docs/results/planner_forecasters.json`` and the section ``planners`` of
``docs/results.md``.

    python examples/planner_forecasters.py --n 1000 --workers 2
"""

from __future__ import annotations

import argparse
import json
import time

from sb3_uam.evaluation import format_table, run_flights, summarise
from sb3_uam.experiments import REPO_ROOT, write_section


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--forecasters", nargs="*", default=["cv", "glppm", "imm"])
    parser.add_argument("--densities", nargs="*", type=float, default=[80, 120])
    args = parser.parse_args(argv)
    policies = [f"planner:{name}" for name in args.forecasters] + ["oracle"]
    results: dict[str, dict] = {}
    lines = [
        "## The sampling planner with each forecaster",
        "",
        f"{args.n} flight tests per row, seeds {args.seed}..{args.seed + args.n - 1}; the planner holds each action for "
        "k = 6 steps (3 s), ranks paths that stay inside first, then by separation capped at d_safe + 10 m, then by goal progress. "
        f"Produced by `python examples/planner_forecasters.py --n {args.n} --seed {args.seed} --workers {args.workers}`.",
    ]
    for density in args.densities:
        rows = {}
        for policy in policies:
            start = time.time()
            rows[policy] = summarise(run_flights(policy, args.n, args.seed, {"density": density}, workers=args.workers))
            rows[policy]["wall_s"] = time.time() - start
        results[f"{density:g}"] = rows
        lines += ["", f"### {density:g} targets/km^2", "", format_table(rows)]
    write_section("planners", "\n".join(lines))
    out = REPO_ROOT / "docs" / "results" / "planner_forecasters.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"n": args.n, "seed": args.seed, "results": results}, indent=2))
    print("\n".join(lines))
    return results


if __name__ == "__main__":
    main()
