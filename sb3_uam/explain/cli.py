"""Explain a trained agent's Q-values with Deep SHAP over the named fused-state features.

    python -m sb3_uam.explain runs/d3qn_uam.zip --out explain/ [--n-background 200 --n-decisions 6 --flights 20]

Flies the agent on validation seeds (>= 500000), records the features extractor's output at every decision, explains
every action's Q-value with shap.DeepExplainer on the Q-network after the extractor (dueling streams included),
verifies additivity, and writes into --out: a figure per sampled decision (sector diagram beside the SHAP bars), the
global maps per decision group (sector and goal contributions by position around the UAV), shap_values.csv and
summary.md.
"""

from __future__ import annotations

import argparse
import logging
import sys

from sb3_uam.evaluation.runner import VALIDATION_SEED
from sb3_uam.explain.shap_values import EXPLAINERS


def parse_kwargs(items: list[str] | None, flag: str = "--env-kwargs") -> dict:
    from sb3_uam.evaluate import parse_kwargs as parse  # one syntax for every CLI (rl-zoo3's name:value)

    return parse(items, flag)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m sb3_uam.explain",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("model", metavar="MODEL", help="a saved model (.zip) or pretrained:NAME")
    parser.add_argument("--out", required=True, help="output folder (created)")
    parser.add_argument("--n-background", type=int, default=200, help="background states for the expected value")
    parser.add_argument("--n-decisions", type=int, default=6, help="decisions explained locally (figure and table each)")
    parser.add_argument("--steps", nargs="*", default=None, metavar="SEED:STEP", help="explain these decisions instead")
    parser.add_argument("--flights", type=int, default=20, help="flights recorded")
    parser.add_argument("--seed", type=int, default=VALIDATION_SEED, help="first flight seed (validation seeds, >= 500000)")
    parser.add_argument("--n-explain", type=int, default=300, help="states explained for the global maps")
    parser.add_argument("--max-steps", type=int, default=None, help="cap on each flight's decisions")
    parser.add_argument(
        "--explainer", choices=EXPLAINERS, default="auto", help="auto: Deep SHAP, expected gradients if it raises"
    )
    parser.add_argument("--env-kwargs", nargs="*", default=None, metavar="NAME:VALUE")
    parser.add_argument("--algo", default="d3qn", help="algorithm of a model path (d3qn or dqn)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    from sb3_uam.explain.report import explain_agent, parse_steps

    try:
        steps = parse_steps(args.steps)
        env_kwargs = parse_kwargs(args.env_kwargs)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    result = explain_agent(
        args.model,
        args.out,
        n_background=args.n_background,
        n_decisions=args.n_decisions,
        n_flights=args.flights,
        seed=args.seed,
        env_kwargs=env_kwargs,
        steps=steps,
        n_explain=args.n_explain,
        explainer=args.explainer,
        algo=args.algo,
        max_steps=args.max_steps,
    )
    e = result.explanation
    print(f"explained {len(result.explained)} states with shap.{'DeepExplainer' if e.explainer == 'deep' else 'GradientExplainer'}; "
          f"additivity error {e.additivity_error:.3g} (tolerance {e.tolerance:.3g})")  # fmt: skip
    for path in result.files.values():
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
