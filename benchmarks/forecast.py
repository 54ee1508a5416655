"""Forecaster speed: milliseconds per call at 16 tracks (one observation's K) and at 1024 tracks, one thread.

``python benchmarks/forecast.py --json out.json`` prints (and writes) ``{"glppm": {"ms_b16": ..., "ms_b1024": ...}, ...}``.
Inputs are real evaluation-style histories from the environment (so gaps and short tracks are included);
each figure is the median over repeated calls under ``torch.inference_mode``. GLPPM is also timed as
``glppm@runner``: :class:`~sb3_uam.prediction.inference.GLPPMRunner`, the training wrapper's fast path (its position
at t+k only). With ``--scan`` the learned
Mamba models are also timed with mambapy's parallel scan (``<name>@pscan``) beside the sequential default.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import torch

from sb3_uam.prediction import FORECASTER_NAMES, generate_dataset, load_forecaster
from sb3_uam.prediction.inference import GLPPMRunner
from sb3_uam.prediction.models import GlobalAssociationBlock, set_parallel_scan


def time_call(model: Any, tracks: Any, mask: Any, min_seconds: float = 1.0, max_calls: int = 500) -> float:
    """Median ms per call of ``model(tracks, mask)`` (a module on tensors or a runner on arrays)."""
    with torch.inference_mode():
        for _ in range(3):
            model(tracks, mask)
        times: list[float] = []
        start = time.perf_counter()
        while len(times) < max_calls and (time.perf_counter() - start < min_seconds or len(times) < 5):
            t = time.perf_counter()
            model(tracks, mask)
            times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", default=None)
    parser.add_argument("--models", default=",".join(FORECASTER_NAMES))
    parser.add_argument("--seconds", type=float, default=1.0, help="time per figure")
    parser.add_argument("--scan", action="store_true", help="also time the parallel scan")
    parser.add_argument("--profile", default=None, help="print torch.profiler's top operators for this forecaster at 16 tracks")
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = generate_dataset(1024, seed=0)
    tracks, mask = torch.from_numpy(data["tracks"]), torch.from_numpy(data["track_mask"])
    results: dict[str, dict[str, float]] = {}
    for name in args.models.split(","):
        model = load_forecaster(name)
        variants = [(name, False)]
        if args.scan and any(isinstance(m, GlobalAssociationBlock) for m in model.modules()):
            variants.append((f"{name}@pscan", True))
        for label, pscan in variants:
            set_parallel_scan(model, pscan)
            results[label] = {
                "ms_b16": round(time_call(model, tracks[:16], mask[:16], args.seconds), 4),
                "ms_b1024": round(time_call(model, tracks, mask, args.seconds, max_calls=50), 3),
            }
            print(label, results[label], flush=True)
        if GLPPMRunner.supports(model):  # the training wrapper's fast path: the position at t+k, NumPy in and out
            runner = GLPPMRunner(model)
            tr, ob = tracks.numpy(), mask.numpy() > 0.5
            results[f"{name}@runner"] = {
                "ms_b16": round(time_call(runner, tr[:16], ob[:16], args.seconds), 4),
                "ms_b1024": round(time_call(runner, tr, ob, args.seconds, max_calls=50), 3),
            }
            print(f"{name}@runner", results[f"{name}@runner"], flush=True)
    print(json.dumps(results, indent=2))
    if args.profile:
        from torch.profiler import profile

        model = load_forecaster(args.profile)
        with torch.inference_mode():
            for _ in range(10):
                model(tracks[:16], mask[:16])
            with profile() as prof:
                for _ in range(100):
                    model(tracks[:16], mask[:16])
        print(f"{args.profile} at 16 tracks, 100 calls:")
        print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=15))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
