"""``sb3-uam COMMAND ...``: one console script for the package's CLIs, each given the rest of argv."""

from __future__ import annotations

import importlib
import sys

USAGE = """usage: sb3-uam COMMAND [ARGS ...]

commands:
  train         rl-zoo3's train with d3qn and this package's hyperparameters (-optimize tunes with Optuna)
  enjoy         rl-zoo3's enjoy (--no-render without a display)
  record-video  rl-zoo3's record_video (an mp4)
  evaluate      seeded flight tests with 95% intervals (sb3_uam.evaluate)

sb3-uam COMMAND --help shows a command's options."""

COMMANDS = {
    "train": "sb3_uam.train",
    "enjoy": "sb3_uam.enjoy",
    "record-video": "sb3_uam.record_video",
    "evaluate": "sb3_uam.evaluate",
}


def main(argv: list[str] | None = None) -> int:
    """Run ``sb3-uam COMMAND ARGS``; returns the exit status (the console script passes it to ``sys.exit``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        raise SystemExit(0 if argv else 2)
    command = argv[0].replace("_", "-")
    if command not in COMMANDS:
        print(f"sb3-uam: unknown command {argv[0]!r}, expected one of {list(COMMANDS)}\n\n{USAGE}", file=sys.stderr)
        raise SystemExit(2)
    # imported on demand: only train, enjoy and record-video import rl-zoo3
    importlib.import_module(COMMANDS[command]).main(argv[1:])
    return 0


if __name__ == "__main__":
    sys.exit(main())
