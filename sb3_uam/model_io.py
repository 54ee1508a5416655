"""Loading saved models and replay buffers with errors that say which file is wrong and how.

``BaseAlgorithm.load`` on a damaged file fails deep inside ``zipfile``, ``json``, ``pickle`` or ``torch``
with a traceback that rarely names the file. :func:`load_model` checks the archive first (present, a zip,
complete, every member passing its CRC, the members a Stable-Baselines3 save always has) and turns what
goes wrong into a ``FileNotFoundError`` or ``ValueError`` that names the file and the fault.

    from sb3_uam import D3QN
    from sb3_uam.model_io import load_model

    model = load_model("runs/d3qn_uam.zip", D3QN, env=env)
"""

from __future__ import annotations

import json
import os
import pickle
import zipfile
import zlib
from pathlib import Path
from typing import Any, TypeVar

from stable_baselines3.common.base_class import BaseAlgorithm

Algorithm = TypeVar("Algorithm", bound=BaseAlgorithm)

ZIP_LOCAL_HEADER = b"PK\x03\x04"  # every zip archive written by Python's zipfile starts with this
EMPTY_ZIP = b"PK\x05\x06"  # an archive without members starts with its end-of-directory record
REQUIRED_MEMBERS = ("data", "policy.pth")  # what BaseAlgorithm.save always writes
# What a damaged file raises inside SB3's loaders (zipfile, zlib, json, pickle, torch, SB3's own checks).
_LOAD_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    EOFError,
    pickle.UnpicklingError,
    KeyError,
    ValueError,
    RuntimeError,
    AssertionError,
    AttributeError,
    OSError,
)


def resolve_model_path(path: str | os.PathLike) -> Path:
    """The file SB3 would read for ``path``: ``path`` itself, or ``path + ".zip"`` when only that exists.

    Raises:
        FileNotFoundError: neither exists (the message names both).
    """
    file = Path(path)
    if file.exists():
        return file
    with_suffix = file.with_name(file.name + ".zip")
    if file.suffix != ".zip" and with_suffix.exists():
        return with_suffix
    tried = f" (nor {with_suffix})" if file.suffix != ".zip" else ""
    raise FileNotFoundError(f"model file {file} does not exist{tried}")


def check_model_zip(path: str | os.PathLike) -> Path:
    """Check that ``path`` holds a complete, uncorrupted Stable-Baselines3 model archive; return the file checked.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: it is a directory, empty, not a zip archive, a truncated zip, a zip with a member failing its
            CRC, a zip that is not an SB3 save, or one whose ``data`` member is not JSON (the message says which).
    """
    file = resolve_model_path(path)
    if file.is_dir():
        raise ValueError(f"model file {file} is a directory, not a saved model (.zip written by model.save())")
    size = file.stat().st_size
    if size == 0:
        raise ValueError(f"model file {file} is empty (0 bytes): the save was interrupted or the copy is incomplete")
    with open(file, "rb") as f:
        head = f.read(30)  # a zip local file header: signature, fields, then the first member's name
        first_member = f.read(int.from_bytes(head[26:28], "little")) if head[:4] == ZIP_LOCAL_HEADER else b""
    truncated = ValueError(
        f"model file {file} is a truncated zip archive ({size} bytes, its central directory is missing): "
        "the save was interrupted or the copy is incomplete"
    )
    if not zipfile.is_zipfile(file):
        if head[:4] == ZIP_LOCAL_HEADER:
            raise truncated
        raise ValueError(
            f"model file {file} is not a zip archive (it starts with {head[:4]!r}); a saved model is the .zip "
            "written by model.save()"
        )
    try:
        with zipfile.ZipFile(file) as archive:
            names = archive.namelist()
            if first_member and first_member.decode("utf-8", "replace") not in names:
                # the directory zipfile found belongs to an archive nested inside (torch's .pth members are
                # zips themselves): this archive's own directory was cut off
                raise truncated
            missing = [name for name in REQUIRED_MEMBERS if name not in names]
            if missing:
                raise ValueError(
                    f"model file {file} is a zip archive but not a Stable-Baselines3 model save: members {missing} "
                    f"are missing (it holds {sorted(names)[:10]})"
                )
            bad = archive.testzip()  # reads every member and checks its CRC
            if bad is not None:
                raise ValueError(f"model file {file} is corrupt: member {bad!r} fails its CRC check")
            try:
                json.loads(archive.read("data").decode())
            except (UnicodeDecodeError, json.JSONDecodeError) as error:
                raise ValueError(f"model file {file} is corrupt: its 'data' member is not valid JSON ({error})") from None
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError) as error:
        raise ValueError(f"model file {file} is a corrupt zip archive: {type(error).__name__}: {error}") from None
    return file


def load_model(path: str | os.PathLike, algo_cls: type[Algorithm], **kwargs: Any) -> Algorithm:
    """``algo_cls.load(path, **kwargs)`` after :func:`check_model_zip`, with any failure naming the file.

    Args:
        path: the saved model (``.zip``; the suffix may be left out, as for SB3's ``load``).
        algo_cls: the algorithm class, e.g. :class:`sb3_uam.D3QN`.
        **kwargs: passed to ``algo_cls.load`` (``env``, ``device``, ``custom_objects``, ...).

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file is damaged or not a model ``algo_cls`` can load (the message names the file).
    """
    file = check_model_zip(path)
    try:
        return algo_cls.load(file, **kwargs)
    except _LOAD_ERRORS as error:
        raise ValueError(
            f"model file {file} could not be loaded as {algo_cls.__name__}: {type(error).__name__}: {error}"
        ) from error


def load_replay_buffer(model: BaseAlgorithm, path: str | os.PathLike) -> None:
    """``model.load_replay_buffer(path)`` with a missing, empty, truncated or foreign file named in the error.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file is empty, truncated, not a pickle, or not a replay buffer.
    """
    file = Path(path)
    if not file.exists():
        raise FileNotFoundError(f"replay buffer file {file} does not exist")
    if file.is_dir() or file.stat().st_size == 0:
        raise ValueError(f"replay buffer file {file} is {'a directory' if file.is_dir() else 'empty (0 bytes)'}")
    previous = getattr(model, "replay_buffer", None)
    try:
        model.load_replay_buffer(file)
    except (EOFError, pickle.UnpicklingError) as error:
        model.replay_buffer = previous  # a failed load leaves the model as it was
        raise ValueError(
            f"replay buffer file {file} is truncated or not a pickled replay buffer: {type(error).__name__}: {error}"
        ) from error
    except (AssertionError, AttributeError, ValueError, TypeError, ImportError, IndexError, KeyError) as error:
        model.replay_buffer = previous
        raise ValueError(f"replay buffer file {file} could not be loaded: {type(error).__name__}: {error}") from error


__all__ = ["check_model_zip", "load_model", "load_replay_buffer", "resolve_model_path"]
