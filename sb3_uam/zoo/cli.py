"""argv handling shared by ``sb3_uam.train``, ``enjoy`` and ``record_video`` (they forward to rl-zoo3's CLIs)."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path

from sb3_uam.zoo.config import DEFAULT_ALGO, config_path


def _flag_index(argv: list[str], names: tuple[str, ...]) -> tuple[int, str | None] | None:
    """Position of the first ``NAME VALUE`` or ``NAME=VALUE`` in argv, with the value when it is inline."""
    for i, arg in enumerate(argv):
        name, sep, value = arg.partition("=")
        if name in names:
            return i, (value if sep else None)
    return None


def flag_value(argv: list[str], names: tuple[str, ...]) -> str | None:
    """The value given to one of ``names`` (``--algo d3qn`` or ``--algo=d3qn``), or None."""
    found = _flag_index(argv, names)
    if found is None:
        return None
    i, inline = found
    if inline is not None:
        return inline
    return argv[i + 1] if i + 1 < len(argv) else None


def with_default(argv: list[str], names: tuple[str, ...], value: str) -> list[str]:
    """argv with ``names[0] value`` appended unless one of ``names`` is already there."""
    return argv if _flag_index(argv, names) is not None else [*argv, names[0], value]


def resolve_config(argv: list[str], algo: str | None) -> list[str]:
    """Point rl-zoo3's ``-conf/--conf-file`` at this package's files.

    For ``d3qn`` without one, ``--conf-file sb3_uam/hyperparams/d3qn.yml`` is added; a value that is not an
    existing path but names a packaged file (``-conf d3qn_agent_cv_fused``) becomes that file's path. Anything else
    (a file, a Python module) goes to rl-zoo3 unchanged.
    """
    names = ("-conf", "--conf-file")
    found = _flag_index(argv, names)
    if found is None:
        return [*argv, "--conf-file", str(config_path(DEFAULT_ALGO))] if algo == DEFAULT_ALGO else argv
    i, inline = found
    value = inline if inline is not None else (argv[i + 1] if i + 1 < len(argv) else None)
    if value is None or Path(value).exists():
        return argv
    try:
        resolved = str(config_path(value))
    except FileNotFoundError:
        return argv  # maybe a Python module, as rl-zoo3 allows
    argv = list(argv)
    if inline is not None:
        argv[i] = f"{argv[i].partition('=')[0]}={resolved}"
    else:
        argv[i + 1] = resolved
    return argv


@contextlib.contextmanager
def sys_argv(prog: str, argv: list[str]) -> Iterator[None]:
    """Run rl-zoo3's argparse-based scripts on ``argv``."""
    saved = sys.argv
    sys.argv = [prog, *argv]
    try:
        yield
    finally:
        sys.argv = saved
