"""Training that survives being killed: periodic atomic checkpoints of model and replay buffer, and resume.

:func:`train_resumable` trains a model to ``total_timesteps``, writing a checkpoint (model ``.zip``, replay
buffer ``.pkl`` and a small ``checkpoint.json``) every ``save_freq`` steps. Run it again with the same
arguments after a crash, a ``kill -9`` or a pre-empted job and it loads the newest complete checkpoint, replay
buffer included, and trains only the steps still missing, so the final ``num_timesteps`` is the one an
uninterrupted run reaches.

Why a kill never leaves a corrupt newest checkpoint: each checkpoint is written into a hidden temporary
folder (``.tmp-step_...``), every file is flushed to disk, and only then is the folder renamed to its final
name ``step_<num_timesteps>``; a rename is atomic, so a folder with a final name is always complete. Loading
also checks the file sizes recorded in ``checkpoint.json`` and the model archive's CRCs
(:func:`sb3_uam.model_io.check_model_zip`), and falls back to the previous checkpoint (with a warning) when the
newest one was damaged afterwards. One trainer per checkpoint folder.

    from sb3_uam import D3QN
    from sb3_uam.checkpointing import train_resumable

    model = train_resumable(lambda: D3QN("MultiInputPolicy", "UAM-v0"), 600_000, "runs/d3qn", save_freq=50_000)
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import stable_baselines3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback

from sb3_uam.model_io import check_model_zip, load_model, load_replay_buffer

CHECKPOINT_PREFIX = "step_"  # complete checkpoints: step_<num_timesteps, 12 digits>
TMP_PREFIX = ".tmp-"  # a checkpoint being written
TRASH_PREFIX = ".trash-"  # an old checkpoint being deleted
META_FILE = "checkpoint.json"
MODEL_FILE = "model.zip"
BUFFER_FILE = "replay_buffer.pkl"


@dataclass(frozen=True)
class Checkpoint:
    """One complete checkpoint folder."""

    path: Path
    num_timesteps: int
    algorithm: str  # the model's class name
    replay_buffer_size: int | None  # ``replay_buffer.size()`` when saved; None without a replay buffer
    files: dict[str, int]  # file name -> size [bytes]

    @property
    def model_path(self) -> Path:
        return self.path / MODEL_FILE

    @property
    def replay_buffer_path(self) -> Path | None:
        return self.path / BUFFER_FILE if BUFFER_FILE in self.files else None


def _folder_name(num_timesteps: int) -> str:
    return f"{CHECKPOINT_PREFIX}{num_timesteps:012d}"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_checkpoint(folder: str | os.PathLike, *, verify: bool = False) -> Checkpoint:
    """The checkpoint in ``folder``, checked: ``checkpoint.json`` readable, every listed file present at its size.

    Args:
        verify: also check every file's sha256 (reads them all) and the model archive's CRCs.

    Raises:
        ValueError: the folder is not a complete, intact checkpoint (the message names the folder and the fault).
    """
    folder = Path(folder)
    meta_path = folder / META_FILE
    try:
        meta = json.loads(meta_path.read_text())
        checkpoint = Checkpoint(
            path=folder,
            num_timesteps=int(meta["num_timesteps"]),
            algorithm=str(meta["algorithm"]),
            replay_buffer_size=None if meta["replay_buffer_size"] is None else int(meta["replay_buffer_size"]),
            files={str(k): int(v) for k, v in meta["files"].items()},
        )
        digests = {str(k): str(v) for k, v in meta["sha256"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
        raise ValueError(f"checkpoint {folder} has no readable {META_FILE}: {type(error).__name__}: {error}") from None
    if MODEL_FILE not in checkpoint.files:
        raise ValueError(f"checkpoint {folder} lists no {MODEL_FILE}")
    for name, size in checkpoint.files.items():
        file = folder / name
        if not file.is_file():
            raise ValueError(f"checkpoint {folder} is missing {name}")
        if file.stat().st_size != size:
            raise ValueError(f"checkpoint {folder}: {name} is {file.stat().st_size} bytes, {size} were written")
        if verify and _sha256(file) != digests.get(name):
            raise ValueError(f"checkpoint {folder}: {name} fails its sha256 checksum (changed after it was written)")
    if verify:
        check_model_zip(checkpoint.model_path)
    return checkpoint


def list_checkpoints(checkpoint_dir: str | os.PathLike) -> list[Checkpoint]:
    """The complete checkpoints in ``checkpoint_dir`` (files at their written sizes), oldest first.

    Damaged ones are skipped with a warning.
    """
    folder = Path(checkpoint_dir)
    if not folder.is_dir():
        return []
    found = []
    for entry in sorted(folder.iterdir()):
        if not (entry.is_dir() and entry.name.startswith(CHECKPOINT_PREFIX)):
            continue
        try:
            found.append(read_checkpoint(entry))
        except ValueError as error:
            warnings.warn(f"skipping damaged checkpoint: {error}", stacklevel=2)
    return sorted(found, key=lambda c: c.num_timesteps)


def latest_checkpoint(checkpoint_dir: str | os.PathLike) -> Checkpoint | None:
    """The newest intact checkpoint in ``checkpoint_dir`` (checksums verified), or None.

    A newest checkpoint damaged after it was written is skipped with a warning, and the one before it is taken.
    """
    for checkpoint in reversed(list_checkpoints(checkpoint_dir)):
        try:
            return read_checkpoint(checkpoint.path, verify=True)
        except ValueError as error:
            warnings.warn(f"skipping damaged checkpoint: {error}", stacklevel=2)
    return None


def _fsync(path: Path) -> None:
    """Flush ``path`` (a file or a folder) to disk, so a rename after it cannot land before its contents."""
    flags = os.O_RDONLY | (os.O_DIRECTORY if path.is_dir() and hasattr(os, "O_DIRECTORY") else 0)
    try:
        fd = os.open(path, flags)
    except OSError:  # some platforms cannot open folders; the rename is still atomic there
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _remove(folder: Path) -> None:
    """Delete a folder so that a kill part-way never leaves a half-deleted folder under a checkpoint's name."""
    trash = folder.with_name(f"{TRASH_PREFIX}{folder.name}-{os.getpid()}")
    os.rename(folder, trash)
    shutil.rmtree(trash, ignore_errors=True)


def remove_stale(checkpoint_dir: str | os.PathLike) -> list[Path]:
    """Delete the leftovers of interrupted saves and deletions (``.tmp-*``, ``.trash-*``); return what was removed."""
    folder = Path(checkpoint_dir)
    removed = []
    if folder.is_dir():
        for entry in folder.iterdir():
            if entry.name.startswith((TMP_PREFIX, TRASH_PREFIX)):
                if entry.is_dir():
                    shutil.rmtree(entry, ignore_errors=True)
                else:
                    entry.unlink(missing_ok=True)
                removed.append(entry)
    return removed


def save_checkpoint(model: BaseAlgorithm, checkpoint_dir: str | os.PathLike, keep: int = 2) -> Checkpoint:
    """Write ``model`` (and its replay buffer, if it has one) as checkpoint ``step_<num_timesteps>``, atomically.

    Keeps the newest ``keep`` checkpoints. Saving twice at the same ``num_timesteps`` returns the existing one.
    """
    folder = Path(checkpoint_dir)
    folder.mkdir(parents=True, exist_ok=True)
    n = int(model.num_timesteps)
    final = folder / _folder_name(n)
    if final.exists():
        return read_checkpoint(final)
    tmp = folder / f"{TMP_PREFIX}{final.name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    model.save(tmp / MODEL_FILE)
    buffer = getattr(model, "replay_buffer", None)
    if buffer is not None:
        model.save_replay_buffer(tmp / BUFFER_FILE)
    files = {p.name: p.stat().st_size for p in sorted(tmp.iterdir())}
    meta = {
        "format": 1,
        "num_timesteps": n,
        "algorithm": type(model).__name__,
        "replay_buffer_size": None if buffer is None else int(buffer.size()),
        "files": files,
        "sha256": {name: _sha256(tmp / name) for name in files},
        "stable_baselines3": stable_baselines3.__version__,
    }
    (tmp / META_FILE).write_text(json.dumps(meta, indent=2) + "\n")
    for name in (*files, META_FILE):
        _fsync(tmp / name)
    _fsync(tmp)
    os.rename(tmp, final)  # the commit point: before it the checkpoint does not exist, after it it is complete
    _fsync(folder)
    for old in list_checkpoints(folder)[:-keep]:
        _remove(old.path)
    return read_checkpoint(final)


def load_checkpoint(checkpoint: Checkpoint, algo_cls: type[BaseAlgorithm], **kwargs: Any) -> BaseAlgorithm:
    """The model of ``checkpoint`` with its replay buffer; ``kwargs`` go to ``algo_cls.load`` (``env``, ``device``).

    Raises:
        ValueError: the checkpoint was written by another algorithm, or its files are damaged (named).
    """
    if checkpoint.algorithm != algo_cls.__name__:
        raise ValueError(
            f"checkpoint {checkpoint.path} holds a {checkpoint.algorithm}, not a {algo_cls.__name__}: "
            "use another checkpoint_dir for another algorithm"
        )
    model = load_model(checkpoint.model_path, algo_cls, **kwargs)
    if checkpoint.replay_buffer_path is not None:
        load_replay_buffer(model, checkpoint.replay_buffer_path)
    if model.num_timesteps != checkpoint.num_timesteps:
        raise ValueError(
            f"checkpoint {checkpoint.path} is named for {checkpoint.num_timesteps} steps, its model holds {model.num_timesteps}"
        )
    return model


class PeriodicCheckpoint(BaseCallback):
    """Saves a checkpoint at the first rollout boundary at or after every multiple of ``save_freq`` steps.

    A rollout boundary (the start of ``collect_rollouts``) is where every collected transition is in the
    replay buffer and the gradient steps for it are done, so a checkpoint holds a state training passes through.
    """

    def __init__(self, checkpoint_dir: str | os.PathLike, save_freq: int, keep: int = 2, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.checkpoint_dir = Path(checkpoint_dir)
        self.save_freq = int(save_freq)
        self.keep = int(keep)
        self.saved: list[Checkpoint] = []
        self._last_saved = 0

    def _init_callback(self) -> None:
        self._last_saved = int(self.model.num_timesteps)

    def _on_rollout_start(self) -> None:
        n = int(self.model.num_timesteps)
        if n // self.save_freq > self._last_saved // self.save_freq:
            self.saved.append(save_checkpoint(self.model, self.checkpoint_dir, self.keep))
            self._last_saved = n
            if self.verbose:
                print(f"checkpoint {self.saved[-1].path} written")

    def _on_step(self) -> bool:
        return True


def train_resumable(
    make_model: Callable[[], BaseAlgorithm],
    total_timesteps: int,
    checkpoint_dir: str | os.PathLike,
    save_freq: int,
    callback: Any = None,
    progress_bar: bool = False,
    *,
    keep: int = 2,
    log_interval: int = 4,
    tb_log_name: str = "run",
    load_kwargs: dict[str, Any] | None = None,
) -> BaseAlgorithm:
    """Train to ``total_timesteps``, checkpointing every ``save_freq`` steps, resuming from the newest checkpoint.

    Args:
        make_model: builds the model with its environment (called once per run, also when resuming: the
            checkpoint's model is loaded onto this model's environment and device).
        total_timesteps: the steps the model ends with (as an uninterrupted ``learn(total_timesteps)``
            would: exactly, when it is a multiple of the steps per rollout, ``train_freq x n_envs`` for DQN).
        checkpoint_dir: where checkpoints live (one trainer per folder).
        save_freq: steps between checkpoints.
        callback: SB3 callback(s) for ``learn``.
        progress_bar: SB3's progress bar.
        keep: how many checkpoints to keep (the newest).
        log_interval, tb_log_name: passed to ``learn``.
        load_kwargs: extra keyword arguments of ``load`` (``custom_objects``, ...).

    Returns:
        The trained model; its newest checkpoint is the final state.

    Raises:
        ValueError: a bad argument, a checkpoint of another algorithm, or one beyond ``total_timesteps``.
    """
    if isinstance(total_timesteps, bool) or not isinstance(total_timesteps, int) or total_timesteps < 0:
        raise ValueError(f"total_timesteps must be an integer >= 0, got {total_timesteps!r}")
    if isinstance(save_freq, bool) or not isinstance(save_freq, int) or save_freq < 1:
        raise ValueError(f"save_freq must be an integer >= 1, got {save_freq!r}")
    if isinstance(keep, bool) or not isinstance(keep, int) or keep < 1:
        raise ValueError(f"keep must be an integer >= 1, got {keep!r}")
    folder = Path(checkpoint_dir)
    folder.mkdir(parents=True, exist_ok=True)
    remove_stale(folder)
    model = make_model()
    if not isinstance(model, BaseAlgorithm):
        raise ValueError(f"make_model must return a Stable-Baselines3 model, got {type(model).__name__}")
    checkpoint = latest_checkpoint(folder)
    if checkpoint is not None:
        if checkpoint.num_timesteps > total_timesteps:
            raise ValueError(
                f"checkpoint {checkpoint.path} is at {checkpoint.num_timesteps} steps, beyond total_timesteps={total_timesteps}"
            )
        model = load_checkpoint(checkpoint, type(model), env=model.get_env(), device=model.device, **(load_kwargs or {}))
    remaining = total_timesteps - model.num_timesteps
    if remaining > 0:
        callbacks: list[BaseCallback] = [PeriodicCheckpoint(folder, save_freq, keep)]
        for extra in callback if isinstance(callback, list) else [callback]:
            if extra is not None:
                callbacks.append(extra if isinstance(extra, BaseCallback) else ConvertCallback(extra))
        model.learn(
            remaining,
            callback=callbacks,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=checkpoint is None,
            progress_bar=progress_bar,
        )
    save_checkpoint(model, folder, keep)
    return model


__all__ = [
    "Checkpoint",
    "PeriodicCheckpoint",
    "latest_checkpoint",
    "list_checkpoints",
    "load_checkpoint",
    "read_checkpoint",
    "remove_stale",
    "save_checkpoint",
    "train_resumable",
]
