"""Calibration of the airspace: 1000 flight tests each of the three baselines at 80 and 120 targets/km^2.

Writes ``docs/results/calibration.json`` and the markdown table ``docs/results/calibration.md``.

    python examples/calibrate_baselines.py --n 1000 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
import time

from sb3_uam.evaluation import format_table, run_flights, summarise

POLICIES = ("straight", "cv-planner", "oracle")
DENSITIES = (80, 120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "docs", "results"))
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    results, sections = {}, []
    for density in DENSITIES:
        rows = {}
        for policy in POLICIES:
            start = time.time()
            rows[policy] = summarise(run_flights(policy, args.n, args.seed, {"density": density}, workers=args.workers))
            rows[policy]["wall_s"] = time.time() - start
        results[str(density)] = rows
        sections.append(f"### {density} targets/km^2\n\n{format_table(rows)}\n")
    with open(os.path.join(args.out, "calibration.json"), "w") as f:
        json.dump({"n": args.n, "seed": args.seed, "results": results}, f, indent=2)
    command = f"python examples/calibrate_baselines.py --n {args.n} --seed {args.seed} --workers {args.workers}"
    text = f"# Baseline calibration\n\n{args.n} flight tests per row, seeds {args.seed}..{args.seed + args.n - 1}, defaults otherwise.\n"
    text += f"Produced by `{command}`.\n\n" + "\n".join(sections)
    with open(os.path.join(args.out, "calibration.md"), "w") as f:
        f.write(text)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
