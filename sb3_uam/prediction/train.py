"""Train a learned forecaster on the environment's own trajectories.

``python -m sb3_uam.prediction.train --model glppm --samples 200000 --epochs 20 --seed 1000000 --out glppm.pt``

Training samples come from flights seeded from ``--seed`` (default 1 000 000), validation samples from
``--val-seed`` (default 500 000); evaluation seeds (from 0) are never touched. Each batch is rotated by a
random angle and mirrored at random (the target model has no preferred direction), the loss is the mean
Euclidean error over the horizon plus the error at the horizon, Adam with a cosine schedule, early stopping
on the validation loss. A checkpoint after every epoch lets ``--resume`` continue where a run stopped; the
output is a small weights file (float32 state_dict + metadata) and the checksum manifest beside it is
rewritten.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from sb3_uam.envs.config import AirspaceConfig
from sb3_uam.prediction.base import ForecastSpec
from sb3_uam.prediction.data import TRAINING_SEED, VALIDATION_SEED, default_cache_dir, generate_dataset
from sb3_uam.prediction.loading import LEARNED_FORECASTERS, save_learned, write_manifest
from sb3_uam.prediction.models import build_learned


def forecast_loss(
    forecast: torch.Tensor, future: torch.Tensor, radius_m: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(loss, ade_m, fde_m)``: loss = mean error over the horizon + error at the horizon, in metres / 10."""
    error = (forecast - future).norm(dim=-1) * radius_m  # (B, k) [m]
    ade, fde = error.mean(), error[:, -1].mean()
    return (ade + fde) / 10.0, ade, fde


def augment(tracks: torch.Tensor, future: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Rotate each sample by a random angle and mirror half of them (zeros stay zeros)."""
    B = tracks.shape[0]
    angle = torch.rand(B, generator=generator) * (2 * math.pi)
    c, s = torch.cos(angle), torch.sin(angle)
    flip = torch.where(torch.rand(B, generator=generator) < 0.5, -1.0, 1.0)
    rot = torch.stack([torch.stack([c, -s * flip], -1), torch.stack([s, c * flip], -1)], -2)  # (B, 2, 2)
    return tracks @ rot.transpose(1, 2), future @ rot.transpose(1, 2)


def evaluate_loss(model: torch.nn.Module, data: dict[str, torch.Tensor], radius: float, batch: int = 4096) -> dict[str, float]:
    model.eval()
    total = {"loss": 0.0, "ade_m": 0.0, "fde_m": 0.0}
    n = data["tracks"].shape[0]
    with torch.inference_mode():
        for i in range(0, n, batch):
            sl = slice(i, i + batch)
            forecast = model(data["tracks"][sl], data["track_mask"][sl])
            loss, ade, fde = forecast_loss(forecast, data["future"][sl], radius)
            w = forecast.shape[0] / n
            total["loss"] += loss.item() * w
            total["ade_m"] += ade.item() * w
            total["fde_m"] += fde.item() * w
    return total


def _tensors(data: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.ascontiguousarray(data[k])) for k in ("tracks", "track_mask", "future")}


def train(
    model_name: str,
    samples: int = 200_000,
    epochs: int = 20,
    seed: int = TRAINING_SEED,
    out: str | Path = "forecaster.pt",
    *,
    val_samples: int | None = None,
    val_seed: int = VALIDATION_SEED,
    batch_size: int = 256,
    lr: float = 3e-3,
    weight_decay: float = 1e-5,
    patience: int = 4,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    threads: int | None = 1,
    max_minutes: float | None = None,
    arch: dict[str, Any] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Train ``model_name`` and write its weights to ``out``; returns the training summary (also in the file)."""
    if model_name not in LEARNED_FORECASTERS:
        raise ValueError(f"model must be one of {list(LEARNED_FORECASTERS)}, got {model_name!r}")
    if threads:
        torch.set_num_threads(threads)
    config = AirspaceConfig()
    spec = ForecastSpec.from_config(config)
    out = Path(out)
    checkpoint = (
        Path(checkpoint) if checkpoint else default_cache_dir() / "checkpoints" / f"{model_name}_seed{seed}_n{samples}.ckpt"
    )
    val_samples = val_samples or max(samples // 10, 5_000)

    train_data = _tensors(generate_dataset(samples, seed, config, progress=progress))
    val_data = _tensors(generate_dataset(val_samples, val_seed, config, progress=progress))

    torch.manual_seed(seed)
    model = build_learned(model_name, spec, **(arch or {}))
    optimizer = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=epochs, eta_min=lr * 0.02)
    generator = torch.Generator().manual_seed(seed)
    state: dict[str, Any] = {
        "epoch": 0,
        "best_loss": float("inf"),
        "best_state": None,
        "bad_epochs": 0,
        "history": [],
        "seconds": 0.0,
    }
    if resume and checkpoint.exists():
        ckpt = torch.load(checkpoint, map_location="cpu", weights_only=False)
        if ckpt["model_name"] != model_name:
            raise ValueError(f"checkpoint {checkpoint} holds {ckpt['model_name']!r}, not {model_name!r}")
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        scheduler.load_state_dict(ckpt["scheduler"])
        generator.set_state(ckpt["generator"])
        state = ckpt["state"]
        scheduler.T_max = epochs  # a resumed run may extend or shorten the schedule
        print(f"resumed {model_name} from {checkpoint} after epoch {state['epoch']}")

    n = train_data["tracks"].shape[0]
    radius = spec.tracking_radius
    started = time.time()
    while state["epoch"] < epochs and state["bad_epochs"] < patience:
        model.train()
        order = torch.randperm(n, generator=generator)
        epoch_start = time.time()
        bar = tqdm(
            range(0, n, batch_size), desc=f"{model_name} epoch {state['epoch'] + 1}/{epochs}", disable=not progress, leave=False
        )
        running = 0.0
        for j, i in enumerate(bar):
            idx = order[i : i + batch_size]
            tracks, future = augment(train_data["tracks"][idx], train_data["future"][idx], generator)
            forecast = model(tracks, train_data["track_mask"][idx])
            loss, _, fde = forecast_loss(forecast, future, radius)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            optimizer.step()
            running = fde.item() if j == 0 else 0.98 * running + 0.02 * fde.item()
            if j % 20 == 0:
                bar.set_postfix(fde_m=f"{running:.2f}")
        bar.close()
        scheduler.step()
        val = evaluate_loss(model, val_data, radius)
        state["epoch"] += 1
        state["seconds"] += time.time() - epoch_start
        state["history"].append({"epoch": state["epoch"], "train_fde_m": running, **{f"val_{k}": v for k, v in val.items()}})
        improved = val["loss"] < state["best_loss"] - 1e-4
        if improved:
            state["best_loss"] = val["loss"]
            state["best_state"] = {k: v.clone() for k, v in model.state_dict().items()}
            state["bad_epochs"] = 0
        else:
            state["bad_epochs"] += 1
        print(
            f"{model_name} epoch {state['epoch']}: train FDE {running:.3f} m, val ADE {val['ade_m']:.3f} m, "
            f"val FDE {val['fde_m']:.3f} m{' (best)' if improved else ''}",
            flush=True,
        )
        checkpoint.parent.mkdir(parents=True, exist_ok=True)
        torch.save(
            {
                "model_name": model_name,
                "model": model.state_dict(),
                "optimizer": optimizer.state_dict(),
                "scheduler": scheduler.state_dict(),
                "generator": generator.get_state(),
                "state": state,
            },
            checkpoint,
        )
        if max_minutes is not None and (time.time() - started) / 60.0 > max_minutes:
            print(f"stopping after {max_minutes} minutes of this run (resume with --resume)")
            break

    if state["best_state"] is not None:
        model.load_state_dict(state["best_state"])
    best = min(state["history"], key=lambda h: h["val_loss"]) if state["history"] else {}
    summary = {
        "model": model_name,
        "train_samples": samples,
        "train_seed": seed,
        "val_samples": val_samples,
        "val_seed": val_seed,
        "epochs_run": state["epoch"],
        "train_seconds": round(state["seconds"], 1),
        "threads": threads,
        "batch_size": batch_size,
        "lr": lr,
        "best_val_ade_m": best.get("val_ade_m"),
        "best_val_fde_m": best.get("val_fde_m"),
        "parameters": sum(p.numel() for p in model.parameters()),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    save_learned(model, out, extra={"training": summary})
    write_manifest(out.parent)
    print(json.dumps(summary))
    return summary


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", required=True, choices=LEARNED_FORECASTERS)
    parser.add_argument("--samples", type=int, default=200_000, help="training samples")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--seed", type=int, default=TRAINING_SEED, help="first training flight seed")
    parser.add_argument("--out", required=True, help="weights file to write (its folder's manifest.json is rewritten)")
    parser.add_argument("--val-samples", type=int, default=None)
    parser.add_argument("--val-seed", type=int, default=VALIDATION_SEED)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--lr", type=float, default=3e-3)
    parser.add_argument("--patience", type=int, default=4, help="epochs without validation improvement before stopping")
    parser.add_argument("--checkpoint", default=None, help="checkpoint file (default: under the data cache)")
    parser.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--max-minutes", type=float, default=None, help="stop (resumably) after this long")
    parser.add_argument("--arch", default=None, help="JSON dict of architecture overrides")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    train(
        args.model,
        args.samples,
        args.epochs,
        args.seed,
        args.out,
        val_samples=args.val_samples,
        val_seed=args.val_seed,
        batch_size=args.batch_size,
        lr=args.lr,
        patience=args.patience,
        checkpoint=args.checkpoint,
        resume=args.resume,
        threads=args.threads,
        max_minutes=args.max_minutes,
        arch=json.loads(args.arch) if args.arch else None,
        progress=not args.no_progress,
    )


if __name__ == "__main__":
    main()
