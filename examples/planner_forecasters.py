"""The sampling planner with each forecaster: is a better forecast worth anything to a classical planner?

Flight tests (seeds from 0) at 80 and 120 targets/km^2 for ``planner:cv`` (= ``cv-planner``), ``planner:glppm``,
``planner:imm`` (any names with ``--forecasters``) and ``oracle`` (the same planner fed the simulator's true future).
Rows accumulate in ``docs/results/planner_forecasters.json`` across runs (a slow forecaster can be run with a smaller
``--n``; the table states each row's flight count), and the section ``planners`` of ``docs/results.md`` shows them all.
Rows the baseline calibration already flew (cv-planner, oracle; same seeds) are reused.

    python examples/planner_forecasters.py --forecasters cv glppm --n 1000
    python examples/planner_forecasters.py --forecasters imm --n 200
"""

from __future__ import annotations

import argparse
import json
import time

from sb3_uam.evaluation import format_table, run_flights, summarise
from sb3_uam.experiments import REPO_ROOT, save_json, write_section

RESULTS = REPO_ROOT / "docs" / "results" / "planner_forecasters.json"
CALIBRATION = REPO_ROOT / "docs" / "results" / "calibration.json"


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--forecasters", nargs="*", default=["cv", "glppm", "imm"])
    parser.add_argument("--densities", nargs="*", type=float, default=[80, 120])
    parser.add_argument("--no-oracle", action="store_true")
    args = parser.parse_args(argv)
    policies = [f"planner:{name}" for name in args.forecasters] + ([] if args.no_oracle else ["oracle"])
    calibration = json.loads(CALIBRATION.read_text()) if CALIBRATION.is_file() else {}
    results: dict[str, dict[str, dict]] = json.loads(RESULTS.read_text())["results"] if RESULTS.is_file() else {}
    for density in args.densities:
        rows = results.setdefault(f"{density:g}", {})
        for policy in policies:
            known = calibration.get("results", {}).get(f"{density:g}", {}).get("cv-planner" if policy == "planner:cv" else policy)
            if known is not None and calibration.get("n") == args.n and calibration.get("seed") == args.seed:
                rows[policy] = {**known, "seed": args.seed, "from": "docs/results/calibration.json"}
                continue
            start = time.time()
            rows[policy] = summarise(run_flights(policy, args.n, args.seed, {"density": density}, workers=args.workers))
            rows[policy].update(seed=args.seed, wall_s=time.time() - start)
            save_json(RESULTS, {"results": results}, indent=2)  # after every row: nothing is lost
    save_json(RESULTS, {"results": results}, indent=2)  # the rows taken from the calibration file too
    lines = [
        "## The sampling planner with each forecaster",
        "",
        "Seeds from 0 (the flight count is per row); the planner holds each action for k = 6 steps (3 s) and ranks paths "
        "that stay inside first, then by separation capped at d_safe + 10 m, then by goal progress. Produced by "
        "`python examples/planner_forecasters.py --forecasters cv glppm --n 1000` and "
        "`python examples/planner_forecasters.py --forecasters imm --n 1000 --no-oracle` (rows accumulate across runs; "
        "`wall_s` in `docs/results/planner_forecasters.json` is each row's time on this shared 2-core machine).",
    ]
    for density, rows in sorted(results.items(), key=lambda item: float(item[0])):
        lines += ["", f"### {density} targets/km^2", "", format_table(rows)]
    write_section("planners", "\n".join(lines))
    print("\n".join(lines))
    return results


if __name__ == "__main__":
    main()
