"""Shared plumbing of the experiment scripts in ``examples/``: which policies exist, and the results document.

Each experiment writes JSON and replaces its own section of ``docs/results.md`` (between HTML comment markers),
so scripts can be rerun in any order without clobbering each other.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

from sb3_uam.agents import AGENTS
from sb3_uam.pretrained import PRETRAINED_DIR, available

REPO_ROOT = Path(__file__).resolve().parent.parent
RESULTS_MD = REPO_ROOT / "docs" / "results.md"
RUNS_DIR = Path(os.environ.get("SB3_UAM_RUNS", REPO_ROOT / "runs"))


def agent_policy(name: str, runs_dir: Path = RUNS_DIR) -> str | None:
    """The policy spec of a trained agent: the shipped one, else ``runs/NAME/best_model.zip``, else None."""
    if name in available():
        return f"pretrained:{name}"
    best = Path(runs_dir) / name / "best_model.zip"
    return str(best) if best.is_file() else None


def policy_identity(spec: str) -> str:
    """``spec`` with the sha256 (16 hex) of the model file behind it, so stored flights of a retrained agent are
    never reused for the new one; controller names (``straight``, ``planner:glppm``, ...) stay as they are."""
    path = PRETRAINED_DIR / f"{spec.split(':', 1)[1]}.zip" if spec.startswith("pretrained:") else Path(spec)
    if not path.is_file():
        return spec
    return f"{spec}#{hashlib.sha256(path.read_bytes()).hexdigest()[:16]}"


def save_json(path: Path, data: object, indent: int | None = None) -> None:
    """Write ``data`` as JSON atomically (a temporary file renamed over ``path``): a killed run leaves the old file or
    the new one, never half of one, so resumable scripts can trust what they read back."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=indent))
    tmp.replace(path)


def trained_agents(names: tuple[str, ...] | list[str] = tuple(AGENTS), runs_dir: Path = RUNS_DIR) -> dict[str, str]:
    """``{agent name: policy spec}`` for the agents that exist, in the given order."""
    found = {name: agent_policy(name, runs_dir) for name in names}
    return {name: spec for name, spec in found.items() if spec is not None}


def write_section(key: str, markdown: str, path: Path = RESULTS_MD) -> None:
    """Replace (or append) the section ``key`` of the results document."""
    begin, end = f"<!-- begin {key} -->", f"<!-- end {key} -->"
    block = f"{begin}\n{markdown.strip()}\n{end}"
    text = path.read_text() if path.is_file() else "# Results\n\nEvery figure below comes from the command printed with it.\n"
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    text = pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
