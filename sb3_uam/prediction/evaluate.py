"""Evaluate every forecaster: ADE and FDE [m] on freshly generated trajectories.

``python -m sb3_uam.prediction.evaluate --n 50000 --seed 0 --json out.json``

Flights are seeded from ``--seed`` (evaluation seeds start at 0; training and validation use 1 000 000 and
500 000). For each forecaster: ADE (mean error over t+1..t+k) and FDE (error at t+k), per horizon h = 1..k
(``per_horizon_ade[h-1]`` is the ADE over 1..h, ``per_horizon_fde[h-1]`` the error at h), per intent mode,
and for short histories (fewer than 5 observations). The markdown table goes into ``docs/prediction.md``
between the evaluation markers (the rest of the page is kept).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sb3_uam.envs.config import AirspaceConfig
from sb3_uam.envs.targets import INTENT_NAMES
from sb3_uam.prediction.data import EVALUATION_SEED, generate_dataset
from sb3_uam.prediction.loading import FORECASTER_NAMES, load_forecaster

SHORT_HISTORY = 5  # [observations] a history with fewer counts as short
BEGIN, END = "<!-- evaluation:begin -->", "<!-- evaluation:end -->"


def errors_m(name: str, data: dict[str, np.ndarray], config: AirspaceConfig, batch: int = 4096) -> np.ndarray:
    """(N, k) Euclidean errors [m] of forecaster ``name`` on ``data``."""
    model = load_forecaster(name, config)
    tracks, mask, future = (torch.from_numpy(data[k]) for k in ("tracks", "track_mask", "future"))
    out = []
    with torch.inference_mode():
        for i in range(0, tracks.shape[0], batch):
            forecast = model(tracks[i : i + batch], mask[i : i + batch])
            out.append(((forecast - future[i : i + batch]).norm(dim=-1) * config.tracking_radius).numpy())
    return np.concatenate(out).astype(np.float64)


def summarise(err: np.ndarray) -> dict[str, Any]:
    if err.shape[0] == 0:
        return {"n": 0}
    per_step = err.mean(axis=0)
    cumulative = np.cumsum(per_step) / np.arange(1, len(per_step) + 1)
    return {
        "n": int(err.shape[0]),
        "ade": float(per_step.mean()),
        "fde": float(per_step[-1]),
        "per_horizon_ade": [float(x) for x in cumulative],
        "per_horizon_fde": [float(x) for x in per_step],
    }


def evaluate(
    n: int, seed: int = EVALUATION_SEED, names: tuple[str, ...] = FORECASTER_NAMES, threads: int | None = None
) -> dict[str, Any]:
    if threads:
        torch.set_num_threads(threads)
    config = AirspaceConfig()
    data = generate_dataset(n, seed, config)
    short = data["n_observed"] < SHORT_HISTORY
    results: dict[str, Any] = {}
    final: dict[str, np.ndarray] = {}
    for name in names:
        start = time.time()
        err = errors_m(name, data, config)
        final[name] = err[:, -1]
        entry = summarise(err)
        entry["fde_standard_error"] = float(err[:, -1].std(ddof=1) / np.sqrt(len(err))) if len(err) > 1 else None
        entry["per_mode"] = {mode: summarise(err[data["mode"] == i]) for i, mode in enumerate(INTENT_NAMES)}
        entry["short_history"] = summarise(err[short])
        results[name] = entry
        print(f"{name}: ADE {entry['ade']:.3f} m, FDE {entry['fde']:.3f} m ({time.time() - start:.1f} s)", flush=True)
    if "glppm" in final:
        # paired difference of the error at t+k against GLPPM (same samples), with its standard error
        for name, fde in final.items():
            diff = fde - final["glppm"]
            results[name]["fde_minus_glppm"] = float(diff.mean())
            results[name]["fde_minus_glppm_se"] = float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else None
    return {
        "n_samples": int(n),
        "seed": int(seed),
        "short_history_below": SHORT_HISTORY,
        "mode_counts": {mode: int((data["mode"] == i).sum()) for i, mode in enumerate(INTENT_NAMES)},
        "short_history_count": int(short.sum()),
        "models": results,
    }


def markdown_table(report: dict[str, Any], command: str) -> str:
    models = report["models"]
    cv_fde = models.get("cv", {}).get("fde")
    header = (
        "| forecaster | ADE [m] | FDE [m] | FDE / CV | "
        + " | ".join(f"FDE {m} [m]" for m in INTENT_NAMES)
        + " | short-history FDE [m] | FDE - GLPPM [m] (paired s.e.) |"
    )
    lines = [
        f"Command: `{command}`",
        "",
        f"{report['n_samples']} samples from evaluation flights seeded from {report['seed']}; modes "
        + ", ".join(f"{k} {v}" for k, v in report["mode_counts"].items())
        + f"; {report['short_history_count']} short histories (< {report['short_history_below']} observations). "
        "ADE: mean error over t+1..t+k; FDE: error at t+k (k = 6, 3 s). Sorted by FDE.",
        "",
        header,
        "|" + " --- |" * (6 + len(INTENT_NAMES)),
    ]
    for name, m in sorted(models.items(), key=lambda kv: kv[1]["fde"]):
        ratio = f"{m['fde'] / cv_fde:.3f}" if cv_fde else "-"
        modes = " | ".join(f"{m['per_mode'][x]['fde']:.3f}" if m["per_mode"][x]["n"] else "-" for x in INTENT_NAMES)
        short = f"{m['short_history']['fde']:.3f}" if m["short_history"]["n"] else "-"
        paired = f"{m['fde_minus_glppm']:+.3f} ({m['fde_minus_glppm_se']:.3f})" if "fde_minus_glppm" in m else "-"
        lines.append(f"| {name} | {m['ade']:.3f} | {m['fde']:.3f} | {ratio} | {modes} | {short} | {paired} |")
    lines += [
        "",
        "Per-horizon FDE [m] (h = 1..k):",
        "",
        "| forecaster | " + " | ".join(f"h={h + 1}" for h in range(len(next(iter(models.values()))["per_horizon_fde"]))) + " |",
    ]
    lines.append("|" + " --- |" * (1 + len(next(iter(models.values()))["per_horizon_fde"])))
    for name, m in sorted(models.items(), key=lambda kv: kv[1]["fde"]):
        lines.append(f"| {name} | " + " | ".join(f"{x:.3f}" for x in m["per_horizon_fde"]) + " |")
    return "\n".join(lines)


def write_doc(table: str, doc: Path) -> None:
    block = f"{BEGIN}\n{table}\n{END}"
    if doc.exists():
        text = doc.read_text()
        if BEGIN in text and END in text:
            head, rest = text.split(BEGIN, 1)
            text = head + block + rest.split(END, 1)[1]
        else:
            text = text.rstrip() + "\n\n## Evaluation\n\n" + block + "\n"
    else:
        text = f"# Trajectory prediction\n\n## Evaluation\n\n{block}\n"
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(text)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=50_000, help="evaluation samples")
    parser.add_argument("--seed", type=int, default=EVALUATION_SEED, help="first evaluation flight seed")
    parser.add_argument("--json", default=None, help="write the report here")
    parser.add_argument("--models", default=",".join(FORECASTER_NAMES), help="comma-separated forecaster names")
    parser.add_argument("--doc", default="docs/prediction.md", help="markdown page to update ('' for none)")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args(argv)
    report = evaluate(args.n, args.seed, tuple(args.models.split(",")), args.threads)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    command = "python -m sb3_uam.prediction.evaluate " + " ".join(argv if argv is not None else sys.argv[1:])
    table = markdown_table(report, command.strip())
    print(table)
    if args.doc:
        write_doc(table, Path(args.doc))


if __name__ == "__main__":
    main()
