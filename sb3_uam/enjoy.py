"""``python -m sb3_uam.enjoy --algo d3qn --env UAM-v0 -f logs/ ...``: rl-zoo3's ``enjoy`` with ``d3qn`` registered.

Every rl-zoo3 flag keeps its meaning (``--no-render`` for no display, ``-n``, ``--exp-id``, ``--load-best``, ...).
``--algo`` defaults to ``d3qn`` and ``-f/--folder`` to ``logs`` (where train writes). A D3QN loads with a
one-transition replay buffer: enjoying needs no memory for one.
"""

from __future__ import annotations

import sys

from sb3_uam.zoo.cli import sys_argv, with_default
from sb3_uam.zoo.config import DEFAULT_ALGO

PROG = "python -m sb3_uam.enjoy"


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    argv = with_default(argv, ("--algo",), DEFAULT_ALGO)
    argv = with_default(argv, ("-f", "--folder"), "logs")

    import rl_zoo3.enjoy

    from sb3_uam import zoo

    zoo.register_for_inference()
    with sys_argv(PROG, argv):
        rl_zoo3.enjoy.enjoy()


if __name__ == "__main__":
    main()
