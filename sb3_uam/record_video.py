"""``python -m sb3_uam.record_video --algo d3qn --env UAM-v0 -f logs/ -n 200 -o videos/``: rl-zoo3's
``record_video`` with ``d3qn`` registered (an mp4 through moviepy).

Every rl-zoo3 flag keeps its meaning. ``--algo`` defaults to ``d3qn`` and ``-f/--folder`` to ``logs``. A D3QN
loads with a one-transition replay buffer.
"""

from __future__ import annotations

import runpy
import sys

from sb3_uam.zoo.cli import sys_argv, with_default
from sb3_uam.zoo.config import DEFAULT_ALGO

PROG = "python -m sb3_uam.record_video"


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    argv = with_default(argv, ("--algo",), DEFAULT_ALGO)
    argv = with_default(argv, ("-f", "--folder"), "logs")

    from sb3_uam import zoo

    zoo.register_for_inference()
    # rl-zoo3's record_video is a script (its work sits under `if __name__ == "__main__"`), so run it as one
    with sys_argv(PROG, argv):
        runpy.run_module("rl_zoo3.record_video", run_name="__main__")


if __name__ == "__main__":
    main()
