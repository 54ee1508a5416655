"""Interrupted and damaged work: resumable training survives ``kill -9``, damaged files fail with named errors.

* :func:`sb3_uam.checkpointing.train_resumable` run in a subprocess, killed with SIGKILL (after its first
  checkpoint, and in the middle of writing its second), then run again: it resumes from the newest complete
  checkpoint (``num_timesteps`` and the replay buffer's contents restored), trains only the missing steps and
  ends at exactly the requested total;
* :func:`sb3_uam.model_io.load_model` turns a truncated, garbage, non-zip, empty, foreign, corrupt or missing
  model file into a ``ValueError`` / ``FileNotFoundError`` naming the file and the fault;
* the predictor's weights loader refuses a weights file failing its sha256 checksum, naming the file.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from sb3_uam.checkpointing import (
    BUFFER_FILE,
    TMP_PREFIX,
    latest_checkpoint,
    list_checkpoints,
    save_checkpoint,
    train_resumable,
)
from sb3_uam.d3qn import D3QN
from sb3_uam.model_io import check_model_zip, load_model, load_replay_buffer

TINY = dict(
    learning_starts=100,
    buffer_size=5000,
    batch_size=32,
    train_freq=4,
    target_update_interval=100,
    policy_kwargs=dict(net_arch=[32]),
    seed=0,
    device="cpu",
)


def tiny_d3qn() -> D3QN:
    return D3QN("MlpPolicy", "CartPole-v1", **TINY)


def buffer_digest(buffer) -> str:
    """sha256 of the stored transitions (observations, actions, rewards, dones) up to ``buffer.size()``."""
    n = buffer.size()
    parts = (buffer.observations[:n], buffer.next_observations[:n], buffer.actions[:n], buffer.rewards[:n], buffer.dones[:n])
    return hashlib.sha256(b"".join(np.ascontiguousarray(p).tobytes() for p in parts)).hexdigest()


# ---- kill -9 and resume ----------------------------------------------------------------------------------------
CHILD = textwrap.dedent(
    """
    import hashlib, json, sys, time
    from pathlib import Path

    import numpy as np
    import torch

    torch.set_num_threads(1)
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_uam.checkpointing import train_resumable
    from sb3_uam.d3qn import D3QN

    checkpoint_dir, total, save_freq, mode, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], Path(sys.argv[5])
    TINY = json.loads(sys.argv[6])


    def digest(buffer):
        n = buffer.size()
        parts = (buffer.observations[:n], buffer.next_observations[:n], buffer.actions[:n], buffer.rewards[:n], buffer.dones[:n])
        return hashlib.sha256(b"".join(np.ascontiguousarray(p).tobytes() for p in parts)).hexdigest()


    class Record(BaseCallback):
        steps = 0

        def _on_training_start(self):
            b = self.model.replay_buffer
            start = {"num_timesteps": self.model.num_timesteps, "buffer_size": b.size(), "digest": digest(b)}
            (out / "start.json").write_text(json.dumps(start))

        def _on_step(self):
            self.steps += 1
            if mode == "slow":
                time.sleep(0.002)  # leaves the parent time to kill between checkpoints
            return True


    if mode == "hang":  # the second replay-buffer save writes a few bytes, then hangs until killed
        original = D3QN.save_replay_buffer
        calls = []

        def save_replay_buffer(self, path):
            calls.append(path)
            if len(calls) == 2:
                Path(path).write_bytes(b"partial")
                (out / "hanging").write_text(str(path))
                time.sleep(600)
            original(self, path)

        D3QN.save_replay_buffer = save_replay_buffer

    record = Record()
    model = train_resumable(lambda: D3QN("MlpPolicy", "CartPole-v1", **TINY), total, checkpoint_dir, save_freq, callback=record)
    end = {"num_timesteps": model.num_timesteps, "buffer_size": model.replay_buffer.size(), "steps_this_run": record.steps}
    (out / "end.json").write_text(json.dumps(end))
    """
)


def _child(tmp_path: Path, name: str, checkpoint_dir: Path, total: int, save_freq: int, mode: str) -> tuple[list[str], Path]:
    out = tmp_path / name
    out.mkdir()
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    return [sys.executable, str(script), str(checkpoint_dir), str(total), str(save_freq), mode, str(out), json.dumps(TINY)], out


def _wait_for(predicate, process: subprocess.Popen, timeout_s: float = 180.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert process.poll() is None, f"the child ended (rc {process.returncode}) before it could be killed"
        assert time.monotonic() < deadline, "timed out waiting for the child"
        time.sleep(0.02)


@pytest.mark.parametrize("when", ["after_first_checkpoint", "mid_save"])
def test_kill_9_then_resume_ends_at_exact_total(tmp_path, when):
    total, save_freq = 2000, 500
    checkpoint_dir = tmp_path / "checkpoints"
    mode = "slow" if when == "after_first_checkpoint" else "hang"
    command, out1 = _child(tmp_path, "run1", checkpoint_dir, total, save_freq, mode)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    log = open(out1 / "log.txt", "wb")  # a file, not a pipe nobody reads: a full pipe would block the child
    first = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        if when == "after_first_checkpoint":
            _wait_for(lambda: bool(list_checkpoints(checkpoint_dir)), first)
        else:
            _wait_for(lambda: (out1 / "hanging").exists(), first)
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=30)
    finally:
        if first.poll() is None:
            first.kill()
        log.close()
    assert first.returncode == -signal.SIGKILL, (out1 / "log.txt").read_text()
    assert json.loads((out1 / "start.json").read_text())["num_timesteps"] == 0
    assert not (out1 / "end.json").exists(), "the first run must have been killed before it finished"
    if when == "mid_save":
        leftovers = [p for p in checkpoint_dir.iterdir() if p.name.startswith(TMP_PREFIX)]
        assert leftovers and (leftovers[0] / BUFFER_FILE).read_bytes() == b"partial"  # really killed mid-save

    checkpoint = latest_checkpoint(checkpoint_dir)
    assert checkpoint is not None and save_freq <= checkpoint.num_timesteps < total
    if when == "mid_save":
        assert checkpoint.num_timesteps < 2 * save_freq  # the half-written second one is not taken for a checkpoint
    assert checkpoint.replay_buffer_size == checkpoint.num_timesteps  # one env, buffer not yet full
    with open(checkpoint.replay_buffer_path, "rb") as f:
        saved_digest = buffer_digest(pickle.load(f))

    command, out2 = _child(tmp_path, "run2", checkpoint_dir, total, save_freq, "normal")
    second = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stdout + second.stderr
    start = json.loads((out2 / "start.json").read_text())
    end = json.loads((out2 / "end.json").read_text())
    assert start["num_timesteps"] == checkpoint.num_timesteps  # resumed, not restarted
    assert start["buffer_size"] == checkpoint.replay_buffer_size
    assert start["digest"] == saved_digest  # the very transitions of the checkpoint, not just their count
    assert end["num_timesteps"] == total
    assert end["steps_this_run"] == total - checkpoint.num_timesteps  # only the missing steps were trained
    assert end["buffer_size"] == total
    assert not any(p.name.startswith(TMP_PREFIX) for p in checkpoint_dir.iterdir())  # leftovers cleaned
    assert latest_checkpoint(checkpoint_dir).num_timesteps == total


def test_failed_save_keeps_previous_checkpoint_and_resume_works(tmp_path, monkeypatch):
    torch.set_num_threads(1)
    model = tiny_d3qn()
    model.learn(200)
    good = save_checkpoint(model, tmp_path)
    model.learn(100, reset_num_timesteps=False)

    def crash(path):
        Path(path).write_bytes(b"\x80\x05partial")
        raise KeyboardInterrupt("simulated kill while writing the replay buffer")

    monkeypatch.setattr(model, "save_replay_buffer", crash)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(model, tmp_path)
    assert latest_checkpoint(tmp_path) == good
    monkeypatch.undo()

    resumed = train_resumable(tiny_d3qn, 400, tmp_path, save_freq=1000)
    assert resumed.num_timesteps == 400
    assert resumed.replay_buffer.size() == 400 and latest_checkpoint(tmp_path).num_timesteps == 400
    again = train_resumable(tiny_d3qn, 400, tmp_path, save_freq=1000)  # done: nothing left to train
    assert again.num_timesteps == 400 and [c.num_timesteps for c in list_checkpoints(tmp_path)] == [200, 400]


def test_damaged_newest_checkpoint_falls_back_to_previous(tmp_path):
    model = tiny_d3qn()
    model.learn(100)
    older = save_checkpoint(model, tmp_path)
    model.learn(100, reset_num_timesteps=False)
    newer = save_checkpoint(model, tmp_path)
    data = newer.model_path.read_bytes()
    newer.model_path.write_bytes(data[: len(data) // 2])  # e.g. a disk-full copy
    with pytest.warns(UserWarning, match="step_000000000200"):
        assert latest_checkpoint(tmp_path) == older
    damaged = bytearray(data)
    damaged[len(data) // 2] ^= 0x01  # same size, one bit flipped: only the checksum sees it
    newer.model_path.write_bytes(bytes(damaged))
    with pytest.warns(UserWarning, match="model.zip fails its sha256 checksum"):
        assert latest_checkpoint(tmp_path) == older
    newer.model_path.write_bytes(data)
    buffer = (newer.path / BUFFER_FILE).read_bytes()
    (newer.path / BUFFER_FILE).write_bytes(buffer[:-1] + bytes([buffer[-1] ^ 0x01]))
    with pytest.warns(UserWarning, match="replay_buffer.pkl fails its sha256 checksum"):
        assert latest_checkpoint(tmp_path) == older
    (newer.path / BUFFER_FILE).unlink()
    with pytest.warns(UserWarning, match="missing replay_buffer.pkl"):
        assert latest_checkpoint(tmp_path) == older
    (newer.path / BUFFER_FILE).write_bytes(buffer)
    assert latest_checkpoint(tmp_path) == newer


def test_checkpoint_of_another_algorithm_or_beyond_total_refused(tmp_path):
    from stable_baselines3 import DQN

    model = DQN("MlpPolicy", "CartPole-v1", **{k: v for k, v in TINY.items() if k != "policy_kwargs"})
    model.learn(100)
    save_checkpoint(model, tmp_path / "dqn")
    with pytest.raises(ValueError, match="holds a DQN, not a D3QN"):
        train_resumable(tiny_d3qn, 200, tmp_path / "dqn", save_freq=100)
    with pytest.raises(ValueError, match="beyond total_timesteps=50"):
        train_resumable(lambda: DQN("MlpPolicy", "CartPole-v1", device="cpu"), 50, tmp_path / "dqn", save_freq=100)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="save_freq"):
            train_resumable(tiny_d3qn, 100, tmp_path / "x", save_freq=bad)
    with pytest.raises(ValueError, match="total_timesteps"):
        train_resumable(tiny_d3qn, -5, tmp_path / "x", save_freq=10)


# ---- damaged model files ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def saved_model(tmp_path_factory) -> Path:
    model = tiny_d3qn()
    model.learn(200)
    path = tmp_path_factory.mktemp("model") / "d3qn.zip"
    model.save(path)
    return path


def test_load_model_intact_roundtrip(saved_model):
    original = D3QN.load(saved_model, device="cpu")
    loaded = load_model(saved_model, D3QN, device="cpu")
    assert loaded.num_timesteps == original.num_timesteps == 200
    for a, b in zip(original.policy.parameters(), loaded.policy.parameters(), strict=True):
        assert torch.equal(a, b)
    assert load_model(saved_model.with_suffix(""), D3QN, device="cpu").num_timesteps == 200  # SB3's implicit .zip


def _damaged(saved_model: Path, tmp_path: Path, case: str) -> Path:
    target = tmp_path / f"{case}.zip"
    data = saved_model.read_bytes()
    if case == "truncated":
        target.write_bytes(data[: len(data) // 2])
    elif case == "garbage":
        target.write_bytes(np.random.default_rng(0).bytes(len(data)))
    elif case == "not_zip":
        target.write_text(json.dumps({"policy": "not a model"}))
    elif case == "empty":
        target.write_bytes(b"")
    elif case == "foreign_zip":
        with zipfile.ZipFile(target, "w") as archive:
            archive.writestr("readme.txt", "a zip, but no model")
    elif case == "corrupt_member":
        with zipfile.ZipFile(saved_model) as archive:
            info = archive.getinfo("policy.pth")
        # flip bytes inside policy.pth's stored data (after its local header) so its CRC fails
        start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + info.compress_size // 2
        damaged = bytearray(data)
        for i in range(start, start + 16):
            damaged[i] ^= 0xFF
        target.write_bytes(bytes(damaged))
    elif case == "directory":
        target.mkdir()
    else:
        raise AssertionError(case)
    return target


@pytest.mark.parametrize(
    ("case", "fault"),
    [
        ("truncated", "truncated zip archive"),
        ("garbage", "not a zip archive"),
        ("not_zip", "not a zip archive"),
        ("empty", "is empty"),
        ("foreign_zip", "not a Stable-Baselines3 model save"),
        ("corrupt_member", "corrupt"),
        ("directory", "is a directory"),
    ],
)
def test_damaged_model_file_named_value_error(saved_model, tmp_path, case, fault):
    path = _damaged(saved_model, tmp_path, case)
    with pytest.raises(ValueError, match=fault) as excinfo:
        load_model(path, D3QN, device="cpu")
    assert str(path) in str(excinfo.value)
    # raised by our checks, not a traceback from deep inside zipfile / pickle / torch
    assert Path(str(excinfo.traceback[-1].path)).name == "model_io.py"
    assert excinfo.value.__cause__ is None


def test_missing_model_file_named_file_not_found(tmp_path):
    path = tmp_path / "nowhere" / "model.zip"
    with pytest.raises(FileNotFoundError, match="nowhere/model.zip does not exist"):
        load_model(path, D3QN)
    with pytest.raises(FileNotFoundError, match=r"model does not exist \(nor .*model.zip\)"):
        check_model_zip(tmp_path / "model")


def test_damaged_replay_buffer_named_and_model_unchanged(tmp_path):
    model = tiny_d3qn()
    model.learn(150)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    before = model.replay_buffer
    data = (tmp_path / "buffer.pkl").read_bytes()
    (tmp_path / "truncated.pkl").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated.pkl is truncated or not a pickled replay buffer"):
        load_replay_buffer(model, tmp_path / "truncated.pkl")
    with open(tmp_path / "foreign.pkl", "wb") as f:
        pickle.dump({"not": "a buffer"}, f)
    with pytest.raises(ValueError, match="foreign.pkl could not be loaded"):
        load_replay_buffer(model, tmp_path / "foreign.pkl")
    with pytest.raises(FileNotFoundError, match="missing.pkl"):
        load_replay_buffer(model, tmp_path / "missing.pkl")
    assert model.replay_buffer is before
    load_replay_buffer(model, tmp_path / "buffer.pkl")
    assert model.replay_buffer is not before and buffer_digest(model.replay_buffer) == buffer_digest(before)


# ---- shipped weights failing their checksum ----------------------------------------------------------------------
def test_tampered_weights_refused_naming_the_file(tmp_path):
    from sb3_uam.prediction.base import ForecastSpec
    from sb3_uam.prediction.loading import load_forecaster, save_learned, write_manifest
    from sb3_uam.prediction.models import build_learned

    folder = tmp_path / "weights"
    folder.mkdir()
    for name in ("lstm", "gru"):
        save_learned(build_learned(name, ForecastSpec(), **{f"{name}_hidden": 8, f"{name}_layers": 1}), folder / f"{name}.pt")
    write_manifest(folder)
    load_forecaster("lstm", weights_dir=folder)  # intact: loads
    file = folder / "lstm.pt"
    data = bytearray(file.read_bytes())
    data[len(data) // 2] ^= 0x01  # one bit
    file.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"lstm\.pt fails its sha256 checksum"):
        load_forecaster("lstm", weights_dir=folder)
    load_forecaster("gru", weights_dir=folder)  # the intact file still loads
    shutil.copy(folder / "gru.pt", folder / "mamba.pt")  # present but not in the manifest
    with pytest.raises(ValueError, match=r"mamba\.pt is not listed"):
        load_forecaster("mamba", weights_dir=folder)
    (folder / "manifest.json").unlink()
    with pytest.raises(FileNotFoundError, match="no checksum manifest .* beside weights file gru.pt"):
        load_forecaster("gru", weights_dir=folder)


def test_tampered_shipped_weights_refused(tmp_path):
    from sb3_uam.prediction.loading import LEARNED_FORECASTERS, MANIFEST, WEIGHTS_DIR, load_forecaster

    shipped = json.loads((WEIGHTS_DIR / MANIFEST).read_text())["files"] if (WEIGHTS_DIR / MANIFEST).exists() else {}
    names = [name for name in LEARNED_FORECASTERS if f"{name}.pt" in shipped]
    if not names:
        pytest.skip(f"no shipped weights yet in {WEIGHTS_DIR}")
    copy = tmp_path / "weights"
    shutil.copytree(WEIGHTS_DIR, copy)
    for name in names:
        load_forecaster(name, weights_dir=copy)  # the copy is intact
        file = copy / f"{name}.pt"
        intact = file.read_bytes()
        file.write_bytes(intact[:-1] + bytes([intact[-1] ^ 0x01]))
        with pytest.raises(ValueError, match=rf"{name}\.pt fails its sha256 checksum"):
            load_forecaster(name, weights_dir=copy)
        file.write_bytes(intact)
