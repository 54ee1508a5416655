"""Shipped agents: small model zips inside the package, loaded by name (``pretrained:NAME`` on the command line).

Each agent ``NAME`` is ``NAME.zip`` (an SB3 model: the frozen forecaster's weights travel inside it) beside
``NAME.json`` (its card: algorithm, state, forecaster, training budget, seeds, validation results).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

PRETRAINED_DIR = Path(__file__).resolve().parent


def available() -> list[str]:
    """Names of the shipped agents."""
    return sorted(p.stem for p in PRETRAINED_DIR.glob("*.zip"))


def card(name: str) -> dict[str, Any]:
    """The shipped agent's card (how it was trained, on which seeds, with what budget)."""
    path = _path(name).with_suffix(".json")
    return json.loads(path.read_text()) if path.is_file() else {}


def _path(name: str) -> Path:
    path = PRETRAINED_DIR / f"{name}.zip"
    if not path.is_file():
        shipped = available()
        raise ValueError(f"no pretrained agent {name!r}; shipped: {shipped if shipped else 'none yet'}")
    return path


def load_pretrained(name: str, device: str = "cpu") -> Any:
    """Load the shipped agent ``name`` (without allocating its replay buffer)."""
    from sb3_uam.evaluation.policies import load_model

    algo = card(name).get("algo", "d3qn")
    return load_model(str(_path(name)), algo=algo)


__all__ = ["PRETRAINED_DIR", "available", "card", "load_pretrained"]
