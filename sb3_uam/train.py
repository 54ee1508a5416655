"""``python -m sb3_uam.train --algo d3qn --env UAM-v0 ...``: rl-zoo3's ``train`` with ``d3qn`` registered.

Every rl-zoo3 flag keeps its meaning (``-n``, ``-f``, ``--eval-freq``, ``--env-kwargs``, ``-params``, ``--seed``,
``--vec-env``, ``-P``, ``-tb``, ``-optimize``, ``--n-trials``, ``--max-total-trials``, ``--storage``,
``--study-name``, ...; ``--help`` lists them). What this entry point adds:

- ``--algo`` defaults to ``d3qn``; for ``d3qn``, ``-conf/--conf-file`` defaults to this package's ``d3qn.yml``,
  and a bare name (``-conf d3qn_agent_cv_fused``) names one of its files (``sb3_uam/hyperparams``).
- Evaluation episodes (``--eval-freq`` and tuning) use validation seeds from 500000, the same at every evaluation.
- ``--storage`` with an RDB URL gets Optuna's heartbeat: a trial whose worker died is failed and run again with
  the same parameters by the next worker (``--heartbeat-interval``, ``--grace-period``, ``--max-retry``).
  See docs/tuning.md.
"""

from __future__ import annotations

import argparse
import functools
import sys
from unittest import mock

from sb3_uam.zoo.cli import flag_value, resolve_config, sys_argv, with_default
from sb3_uam.zoo.config import DEFAULT_ALGO
from sb3_uam.zoo.storage import GRACE_PERIOD_S, HEARTBEAT_INTERVAL_S, MAX_RETRY

PROG = "python -m sb3_uam.train"


def build_parser() -> argparse.ArgumentParser:
    """The options this entry point adds to rl-zoo3's (the rest of argv goes to rl-zoo3)."""
    parser = argparse.ArgumentParser(prog=PROG, add_help=False, allow_abbrev=False, description="sb3-uam additions:")
    parser.add_argument(
        "--heartbeat-interval", type=int, default=HEARTBEAT_INTERVAL_S, help="[s] Optuna trial heartbeat (RDB storage)"
    )
    parser.add_argument(
        "--grace-period",
        type=int,
        default=GRACE_PERIOD_S,
        help="[s] after this without a heartbeat a trial is failed and retried",
    )
    parser.add_argument("--max-retry", type=int, default=MAX_RETRY, help="retries of a failed trial (-1: no limit)")
    return parser


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    options, argv = parser.parse_known_args(argv)
    if "-h" in argv or "--help" in argv:
        print(parser.format_help())
    argv = with_default(argv, ("--algo",), DEFAULT_ALGO)
    argv = resolve_config(argv, flag_value(argv, ("--algo",)))

    import rl_zoo3.train

    from sb3_uam import zoo

    zoo.register()
    manager = functools.partial(
        zoo.UAMExperimentManager,
        heartbeat_interval=options.heartbeat_interval,
        grace_period=options.grace_period,
        max_retry=None if options.max_retry < 0 else options.max_retry,
    )
    with mock.patch.object(rl_zoo3.train, "ExperimentManager", manager), sys_argv(PROG, argv):
        rl_zoo3.train.train()


if __name__ == "__main__":
    main()
