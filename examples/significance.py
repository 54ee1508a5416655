"""The paper's Case 4 test (Table 7): is the method's success rate higher than the baseline's?

``--samples`` samples of ``--flights`` flight tests per policy (sample i flies seeds i*flights .. (i+1)*flights - 1,
the same seeds for both policies), the success rate of each sample, and scipy's two-sided Mann-Whitney U test
at alpha 0.05. Writes ``docs/results/significance.json``, ``docs/img/significance_box.png`` and the section
``significance`` of ``docs/results.md``.

    python examples/significance.py --samples 100 --flights 100 --workers 2
"""

from __future__ import annotations

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.stats import mannwhitneyu  # noqa: E402
from tqdm import tqdm  # noqa: E402

from sb3_uam.evaluation import run_flights  # noqa: E402
from sb3_uam.experiments import REPO_ROOT, RUNS_DIR, agent_policy, policy_identity, save_json, write_section  # noqa: E402

FLIGHTS = RUNS_DIR / "results" / "ablation_flights.json"  # written by examples/ablation.py
CACHE = RUNS_DIR / "results" / "significance_flights.json"  # this script's own flights, kept as it goes


def sample_success_rates(
    name: str, policy: str, samples: int, flights: int, seed: int, workers: int, chunk: int = 500
) -> list[float]:
    """Success rate of each sample; flights already flown on the same seeds by the same model file (by the
    ablation, or by an earlier, interrupted run of this script: outcomes are kept in
    ``runs/results/significance_flights.json`` after every ``chunk`` flights) are reused, not flown again."""
    needed = samples * flights
    outcomes: list[str] = []
    identity = policy_identity(policy)
    for store in (FLIGHTS, CACHE):
        if store.is_file():
            stored = json.loads(store.read_text())
            same = stored.get("seed") == seed and stored.get("identities", {}).get(name) == identity
            more = stored["outcomes"].get(name, []) if same else []
            if len(more) > len(outcomes):
                outcomes = more
    cache = json.loads(CACHE.read_text()) if CACHE.is_file() else {}
    if cache.get("seed") != seed:
        cache = {"seed": seed, "outcomes": {}, "identities": {}}
    with tqdm(total=needed, initial=min(len(outcomes), needed), desc=f"{name} flights") as bar:
        while len(outcomes) < needed:
            n = min(chunk, needed - len(outcomes))
            records = run_flights(policy, n, seed + len(outcomes), {}, workers=workers, progress=False)
            outcomes = outcomes + [r.outcome for r in records]
            cache["outcomes"][name] = outcomes
            cache.setdefault("identities", {})[name] = identity
            save_json(CACHE, cache)  # an interrupted run resumes from the last chunk
            bar.update(n)
    success = np.array([o == "goal" for o in outcomes[:needed]], dtype=float).reshape(samples, flights)
    return success.mean(axis=1).tolist()


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="glppm-fused")
    parser.add_argument("--baseline", default="d3qn-baseline")
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--flights", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    specs = {}
    for name in (args.method, args.baseline):
        specs[name] = agent_policy(name) or name  # an agent if trained, else a controller name
    rates = {
        name: sample_success_rates(name, spec, args.samples, args.flights, args.seed, args.workers) for name, spec in specs.items()
    }
    test = mannwhitneyu(rates[args.method], rates[args.baseline], alternative="two-sided")
    result = {
        "samples": args.samples,
        "flights_per_sample": args.flights,
        "seeds": [args.seed, args.seed + args.samples * args.flights - 1],
        "policies": specs,
        "mean_success": {k: float(np.mean(v)) for k, v in rates.items()},
        "median_success": {k: float(np.median(v)) for k, v in rates.items()},
        "U": float(test.statistic),
        "p_value": float(test.pvalue),
        "significant_at_0.05": bool(test.pvalue < 0.05),
        "sample_success_rates": rates,
    }
    (REPO_ROOT / "docs" / "results").mkdir(parents=True, exist_ok=True)
    (REPO_ROOT / "docs" / "results" / "significance.json").write_text(json.dumps(result, indent=2))
    figure, ax = plt.subplots(figsize=(5, 4), layout="constrained")
    ax.boxplot([rates[args.method], rates[args.baseline]], tick_labels=[args.method, args.baseline])
    ax.set_ylabel(f"success rate per sample of {args.flights} flights")
    ax.set_title(f"Mann-Whitney U = {test.statistic:.0f}, p = {test.pvalue:.2g}")
    image = REPO_ROOT / "docs" / "img" / "significance_box.png"
    image.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(image, dpi=110)
    command = f"python examples/significance.py --samples {args.samples} --flights {args.flights} --seed {args.seed} --workers {args.workers}"
    verdict = "significantly different" if test.pvalue < 0.05 else "not significantly different"
    text = (
        f"## Significance (Table 7)\n\n{args.samples} samples of {args.flights} flight tests per policy "
        f"(seeds {result['seeds'][0]}..{result['seeds'][1]}, the same for both), two-sided Mann-Whitney U (scipy), alpha 0.05. "
        f"Produced by `{command}`.\n\n| policy | mean success | median success |\n|---|---|---|\n"
        + "".join(f"| {k} | {result['mean_success'][k]:.4f} | {result['median_success'][k]:.4f} |\n" for k in specs)
        + f"\nU = {test.statistic:.1f}, p = {test.pvalue:.3g}: the two are {verdict} at alpha 0.05.\n\n"
        "![success rate per sample](img/significance_box.png)\n"
    )
    write_section("significance", text)
    print(json.dumps({k: v for k, v in result.items() if k != "sample_success_rates"}, indent=2))
    return result


if __name__ == "__main__":
    main()
