"""``python -m sb3_uam.evaluate POLICY ... --n N --seed S --env-kwargs density:120 --json out.json``.

Runs N seeded flight tests per policy (seeds S .. S+N-1, deterministic actions), prints a markdown table
with 95% Wilson intervals and writes JSON. POLICY: ``straight``, ``cv-planner``, ``oracle``,
``planner:FORECASTER``, ``pretrained:NAME`` or a saved model's path.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from typing import Any

from sb3_uam.evaluation.runner import EVALUATION_SEED, run_flights
from sb3_uam.evaluation.stats import format_table, summarise


def parse_kwargs(items: list[str] | None, flag: str = "--env-kwargs") -> dict[str, Any]:
    """``["density:120", "sense_boundary:False"]`` -> ``{"density": 120, "sense_boundary": False}`` (rl-zoo3's syntax)."""
    result: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition(":")
        if not sep or not key:
            raise ValueError(f"{flag} items must look like name:value, got {item!r}")
        try:
            result[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            result[key] = value  # a bare string such as forecaster:cv
    return result


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sb3_uam.evaluate", description=__doc__.split("\n\n")[1])
    parser.add_argument("policies", nargs="+", metavar="POLICY")
    parser.add_argument("--n", type=int, default=100, help="flight tests per policy")
    parser.add_argument("--seed", type=int, default=EVALUATION_SEED, help="first seed (reported results start at 0)")
    parser.add_argument("--env-kwargs", nargs="*", default=None, metavar="NAME:VALUE")
    parser.add_argument("--workers", type=int, default=1, help="processes; the results are the same for any number")
    parser.add_argument("--algo", default="d3qn", help="algorithm of a model path (d3qn, dqn, ppo, qrdqn, ...)")
    parser.add_argument("--json", default=None, help="write the summaries here")
    parser.add_argument("--flights-json", default=None, help="also write every flight's record here")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = build_parser().parse_args(argv)
    try:
        env_kwargs = parse_kwargs(args.env_kwargs)
        summaries, flights = {}, {}
        for policy in args.policies:
            records = run_flights(
                policy, args.n, args.seed, env_kwargs, workers=args.workers, algo=args.algo, progress=not args.no_progress
            )
            summaries[policy] = summarise(records)
            flights[policy] = [r.to_dict() for r in records]
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from error
    print(f"\n{args.n} flight tests per policy, seeds {args.seed}..{args.seed + args.n - 1}, env {env_kwargs or 'defaults'}\n")
    print(format_table(summaries))
    meta = {"seed": args.seed, "env_kwargs": env_kwargs}
    result: dict[str, Any] = {**summaries[args.policies[0]], "policy": args.policies[0], **meta}
    if len(args.policies) > 1:
        result = {"policies": summaries, **meta}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    if args.flights_json:
        with open(args.flights_json, "w") as f:
            json.dump(flights, f)
    return result


if __name__ == "__main__":
    main()
