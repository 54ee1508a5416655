"""Optuna storages for distributed tuning: RDB URLs with heartbeat and retry, journal files."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import optuna
from optuna.exceptions import ExperimentalWarning
from optuna.storages import BaseStorage, JournalStorage, RDBStorage

try:  # Optuna >= 4.9 renamed the retry callback and RDBStorage's argument
    from optuna.storages import RetryHeartbeatStaleTrialCallback as RetryCallback

    RETRY_ARGUMENT = "heartbeat_stale_trial_callback"
except ImportError:  # pragma: no cover - older Optuna
    from optuna.storages import RetryFailedTrialCallback as RetryCallback

    RETRY_ARGUMENT = "failed_trial_callback"

JOURNAL_SUFFIX = ".log"  # rl-zoo3 reads a --storage ending so as an Optuna journal file
HEARTBEAT_INTERVAL_S = 60  # [s] a running trial's worker writes a heartbeat this often
GRACE_PERIOD_S = 180  # [s] a running trial without a heartbeat this long belongs to a dead worker
MAX_RETRY = 3  # times a dead worker's trial is run again with the same parameters
SCHEMA_ATTEMPTS = 5  # workers started together on a new database race to create its tables


def make_storage(
    storage: str | BaseStorage | None,
    heartbeat_interval: int = HEARTBEAT_INTERVAL_S,
    grace_period: int = GRACE_PERIOD_S,
    max_retry: int | None = MAX_RETRY,
) -> str | BaseStorage | None:
    """Build the Optuna storage named by ``--storage``.

    Args:
        storage: ``None`` (in memory), a journal file path (``*.log``, rl-zoo3's convention), an RDB URL
            (``sqlite:///study.db``, ``postgresql://user:password@host/db``, ``mysql+pymysql://...``),
            or a storage object (returned as is).
        heartbeat_interval: [s] heartbeat period of a running trial (RDB only), an integer as Optuna requires.
        grace_period: [s] a running trial whose heartbeat is older than this is failed by the next worker
            that starts a trial, and retried with the same parameters (RDB only).
        max_retry: retries per failed trial; ``None``: no limit.

    Returns:
        What ``optuna.create_study(storage=...)`` accepts.

    Raises:
        ValueError: a heartbeat setting out of range.
    """
    if storage is None or not isinstance(storage, str):
        return storage
    if storage.endswith(JOURNAL_SUFFIX):
        # Optuna's journal storage has no heartbeat: a dead worker's trial stays RUNNING (docs/tuning.md)
        Path(storage).parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(optuna.storages.journal.JournalFileBackend(storage))
    if not (isinstance(heartbeat_interval, int) and heartbeat_interval > 0):
        raise ValueError(f"heartbeat_interval must be an integer > 0 s, got {heartbeat_interval!r}")
    if not (isinstance(grace_period, int) and grace_period > heartbeat_interval):
        raise ValueError(f"grace_period must be an integer > heartbeat_interval ({heartbeat_interval} s), got {grace_period!r}")
    if max_retry is not None and max_retry < 0:
        raise ValueError(f"max_retry must be >= 0 or None, got {max_retry}")
    engine_kwargs = {}
    if storage.startswith("sqlite"):
        # several workers on one SQLite file wait for its lock instead of failing at once
        engine_kwargs = {"connect_args": {"timeout": 60}}
    from sqlalchemy.exc import SQLAlchemyError

    for attempt in range(SCHEMA_ATTEMPTS):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ExperimentalWarning)  # heartbeat and retry are experimental in Optuna
                return RDBStorage(
                    storage,
                    engine_kwargs=engine_kwargs,
                    heartbeat_interval=heartbeat_interval,
                    grace_period=grace_period,
                    **{RETRY_ARGUMENT: RetryCallback(max_retry=max_retry)},
                )
        except SQLAlchemyError:
            # another worker is creating the tables of a new database (Optuna stamps the schema version once)
            if attempt == SCHEMA_ATTEMPTS - 1:
                raise
            time.sleep(0.5 * (attempt + 1))
    raise AssertionError("unreachable")
