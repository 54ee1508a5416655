"""Building and loading forecasters by name; the shipped weights and their checksum manifest; the env hook."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sb3_uam.prediction.base import Forecaster, ForecastSpec
from sb3_uam.prediction.classical import ConstantAccelerationForecaster, ConstantVelocityForecaster, IMMForecaster

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
MANIFEST = "manifest.json"

LEARNED_FORECASTERS: tuple[str, ...] = ("glppm", "series2", "parallel", "lstm", "mamba", "gru")
CLASSICAL_FORECASTERS: dict[str, type[Forecaster]] = {
    "cv": ConstantVelocityForecaster,
    "ca": ConstantAccelerationForecaster,
    "imm": IMMForecaster,
}
FORECASTER_NAMES: tuple[str, ...] = LEARNED_FORECASTERS + tuple(CLASSICAL_FORECASTERS)


def sha256_of(path: str | os.PathLike) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_manifest(weights_dir: str | os.PathLike = WEIGHTS_DIR) -> dict[str, Any]:
    """(Re)write ``manifest.json`` with the sha256 and size of every ``*.pt`` in ``weights_dir``."""
    folder = Path(weights_dir)
    entries = {p.name: {"sha256": sha256_of(p), "bytes": p.stat().st_size} for p in sorted(folder.glob("*.pt"))}
    manifest = {"format": 1, "files": entries}
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return manifest


def verify_weights(file: str | os.PathLike) -> None:
    """Check ``file`` against the manifest beside it.

    Raises:
        ValueError: the file is missing from the manifest, or its checksum differs (the message names the file).
        FileNotFoundError: the file or the manifest is missing.
    """
    file = Path(file)
    manifest_path = file.parent / MANIFEST
    if not file.exists():
        raise FileNotFoundError(f"weights file {file} does not exist")
    if not manifest_path.exists():
        raise FileNotFoundError(f"no checksum manifest {manifest_path} beside weights file {file.name}")
    entries = json.loads(manifest_path.read_text()).get("files", {})
    if file.name not in entries:
        raise ValueError(f"weights file {file.name} is not listed in {manifest_path}")
    actual = sha256_of(file)
    if actual != entries[file.name]["sha256"]:
        raise ValueError(
            f"weights file {file.name} fails its sha256 checksum (expected {entries[file.name]['sha256']}, got {actual}); "
            f"the file is corrupt or was changed without updating {MANIFEST}"
        )


def save_learned(model: Forecaster, file: str | os.PathLike, extra: dict[str, Any] | None = None) -> None:
    """Write a weights file: float32 state_dict + name, architecture, spec and ``extra`` metadata."""
    state = {k: v.detach().to(torch.float32).clone() for k, v in model.state_dict().items()}
    payload = {
        "name": model.name,
        "arch": dict(getattr(model, "arch", {})),
        "position_scale_m": getattr(model, "position_scale_m", None),
        "spec": model.spec.as_dict(),
        "state_dict": state,
        "extra": extra or {},
    }
    torch.save(payload, file)


def load_learned_file(file: str | os.PathLike, *, verify: bool = True) -> tuple[Forecaster, dict[str, Any]]:
    """A learned forecaster from one weights file (checked against its manifest unless ``verify=False``)."""
    from sb3_uam.prediction.models import build_learned

    if verify:
        verify_weights(file)
    payload = torch.load(file, map_location="cpu", weights_only=True)
    spec = ForecastSpec(**payload["spec"])
    kwargs = dict(payload["arch"])
    if payload.get("position_scale_m") is not None:
        kwargs["position_scale_m"] = payload["position_scale_m"]
    model = build_learned(payload["name"], spec, **kwargs)
    model.load_state_dict(payload["state_dict"])
    return model, payload.get("extra", {})


def _freeze(model: Forecaster) -> Forecaster:
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


def load_forecaster(name: str, config: Any | None = None, *, weights_dir: str | os.PathLike | None = None) -> Forecaster:
    """A forecaster by name, frozen (no parameter requires grad) and in eval mode.

    Learned forecasters load their shipped weights from the package (``weights/<name>.pt``, verified against
    ``weights/manifest.json``); classical ones are built for ``config``'s geometry.

    Args:
        name: one of :data:`FORECASTER_NAMES`.
        config: an ``AirspaceConfig`` or :class:`ForecastSpec`; a learned forecaster refuses one whose
            dt / history length / horizon / tracking radius differ from its training.
        weights_dir: another folder of weights + manifest (default: the package's own).

    Raises:
        ValueError: unknown name, config mismatch, or a weights file failing its checksum.
    """
    key = name.lower() if isinstance(name, str) else name
    if key in CLASSICAL_FORECASTERS:
        spec = None if config is None else (config if isinstance(config, ForecastSpec) else ForecastSpec.from_config(config))
        return _freeze(CLASSICAL_FORECASTERS[key](spec))
    if key not in LEARNED_FORECASTERS:
        raise ValueError(f"forecaster must be one of {list(FORECASTER_NAMES)}, got {name!r}")
    folder = Path(weights_dir) if weights_dir is not None else WEIGHTS_DIR
    model, _ = load_learned_file(folder / f"{key}.pt")
    if config is not None:
        model.check_config(config)
    return _freeze(model)


class EnvForecasterHook:
    """The environment's forecaster callable around a frozen :class:`Forecaster`.

    ``(tracks (K, T, 2), track_mask (K, T)) -> (K, k, 2)`` NumPy arrays; the model runs once per call under
    ``torch.inference_mode`` on the rows holding any observation; the other rows forecast zeros.
    """

    def __init__(self, model: Forecaster) -> None:
        self.model = model
        self.name = model.name

    def __call__(self, tracks: np.ndarray, track_mask: np.ndarray) -> np.ndarray:
        tracks = np.asarray(tracks, dtype=np.float32)
        mask = np.asarray(track_mask) > 0.5
        k = self.model.spec.forecast_horizon
        out = np.zeros(tracks.shape[:-2] + (k, 2), dtype=np.float32)
        valid = mask.any(axis=-1)
        if valid.any():
            with torch.inference_mode():
                forecast = self.model(torch.from_numpy(tracks[valid]), torch.from_numpy(mask[valid]))
            out[valid] = forecast.numpy()
        return out

    def __repr__(self) -> str:
        return f"EnvForecasterHook({self.name!r})"


def env_forecaster(name: str, config: Any) -> EnvForecasterHook:
    """The environment's forecaster hook for ``name``, checked against ``config`` (see :func:`load_forecaster`)."""
    model = load_forecaster(name, config)
    model.check_config(config)
    return EnvForecasterHook(model)
