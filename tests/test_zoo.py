"""rl-zoo3 entry points: the real CLIs (train, tune, enjoy, record_video, sb3-uam) in subprocesses, tiny budgets.

rl-zoo3 patches Gymnasium globally when imported, so it is only ever imported in the subprocesses.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import optuna
import pytest
import yaml
from stable_baselines3.common.env_util import make_vec_env

from sb3_uam import cli
from sb3_uam.agents import AGENTS
from sb3_uam.zoo.cli import flag_value, resolve_config, with_default
from sb3_uam.zoo.config import config_path
from sb3_uam.zoo.sampler import keeping_policy_kwargs, sample_d3qn_params
from sb3_uam.zoo.seeding import EpisodeSeeds, restart_seeds_on_reset
from sb3_uam.zoo.storage import make_storage

ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
# A small crowded airspace: random flights end (boundary, collision) within ~250 steps, by the env itself,
# so every monitor row carries is_success. (--env-kwargs max_episode_steps:N is taken by gymnasium.make for a
# TimeLimit wrapper, whose truncations carry no is_success.)
SMALL_UAM = ["airspace_size_m:250", "min_start_goal_distance:100", "boundary_margin:20", "start_clearance:20", "density:200"]
# the method's layout at a cheap forecaster: fused state with constant velocity, forecast once per step
UAM_POLICY = [
    "policy_kwargs:dict(features_extractor_class='sb3_uam.features.FusedSectorExtractor', "
    "features_extractor_kwargs=dict(state='fused', forecaster='cv'), net_arch=[32])",
    "vec_env_wrapper:[{'sb3_uam.features.ForecastSectorsVecEnv': {'forecaster': 'cv'}}]",
]
# CartPole trials: learning_starts beyond the budget, so a trial is env steps and one evaluation
TUNE_CARTPOLE = [
    "--env", "CartPole-v1", "-optimize", "--n-evaluations", "1", "--eval-episodes", "1", "--no-optim-plots",
    "--sampler", "random", "--pruner", "none", "--num-threads", "1", "-params", "learning_starts:10000000",
]  # fmt: skip


def run_cli(module: str, *args: str, cwd: Path, timeout: float = 150) -> subprocess.CompletedProcess:
    result = subprocess.run(
        [sys.executable, "-m", module, *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=timeout
    )
    assert result.returncode == 0, f"{module} {' '.join(args)} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result


def start_worker(cwd: Path, *args: str, via_console_script: bool = False) -> subprocess.Popen:
    entry = ["sb3_uam.cli", "train"] if via_console_script else ["sb3_uam.train"]
    return subprocess.Popen(
        [sys.executable, "-m", *entry, *TUNE_CARTPOLE, *args],
        cwd=cwd,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


# ---- in-process parts (no rl-zoo3) ---------------------------------------------------------------------------
def test_import_sb3_uam_does_not_import_rl_zoo3():
    # nor do the zoo modules this file imports in-process (rl-zoo3 would patch Gymnasium for the other tests)
    modules = "sb3_uam, sb3_uam.zoo, sb3_uam.cli, sb3_uam.zoo.cli, sb3_uam.zoo.config, sb3_uam.zoo.sampler, sb3_uam.zoo.seeding, sb3_uam.zoo.storage"
    code = f"import sys, {modules}; assert 'rl_zoo3' not in sys.modules, 'rl_zoo3 imported'"
    subprocess.run([sys.executable, "-c", code], check=True, env=ENV, timeout=60)


def test_default_algo_and_config_are_injected():
    argv = with_default(["--env", "UAM-v0"], ("--algo",), "d3qn")
    assert flag_value(argv, ("--algo",)) == "d3qn"
    assert resolve_config(argv, "d3qn")[-2:] == ["--conf-file", str(config_path("d3qn"))]
    assert resolve_config(["-conf", "d3qn_agent_cv_fused"], "d3qn") == ["-conf", str(config_path("d3qn_agent_cv_fused"))]
    assert resolve_config(["--conf-file=d3qn_ablation_dqn"], "d3qn") == [f"--conf-file={config_path('d3qn_ablation_dqn')}"]
    assert resolve_config(["-conf", "my.module"], "d3qn") == ["-conf", "my.module"]  # rl-zoo3 imports it
    assert resolve_config(["--algo", "dqn"], "dqn") == ["--algo", "dqn"]  # rl-zoo3's own dqn.yml
    assert with_default(["--algo=ppo"], ("--algo",), "d3qn") == ["--algo=ppo"]


def test_sampler_keeps_the_features_extractor():
    base = {
        "features_extractor_class": "sb3_uam.features.FusedSectorExtractor",
        "features_extractor_kwargs": {"forecaster": "glppm", "state": "fused"},
        "net_arch": [256, 256],
    }
    study = optuna.create_study()
    trial = study.ask()
    sampled = keeping_policy_kwargs(sample_d3qn_params, base)(trial, 0, 1, {})
    assert sampled["policy_kwargs"]["features_extractor_kwargs"] == base["features_extractor_kwargs"]
    assert sampled["policy_kwargs"]["features_extractor_class"] == base["features_extractor_class"]
    assert sampled["policy_kwargs"]["net_arch"] == [trial.params["net_width"]] * trial.params["net_depth"]
    for key in ("learning_rate", "batch_size", "buffer_size", "gamma", "exploration_fraction", "exploration_final_eps"):
        assert key in sampled
    assert {"target_update_interval", "train_freq", "gradient_steps"} <= sampled.keys()


def test_storage_settings_are_checked(tmp_path):
    assert make_storage(None) is None
    assert isinstance(make_storage(str(tmp_path / "j" / "study.log")), optuna.storages.JournalStorage)
    with pytest.raises(ValueError, match="grace_period"):
        make_storage(f"sqlite:///{tmp_path}/s.db", heartbeat_interval=5, grace_period=5)
    with pytest.raises(ValueError, match="heartbeat_interval"):
        make_storage(f"sqlite:///{tmp_path}/s.db", heartbeat_interval=0)


def test_evaluation_episodes_use_validation_seeds():
    first_seed = 500_000
    venv = make_vec_env("CartPole-v1", n_envs=2, seed=0, wrapper_class=EpisodeSeeds, wrapper_kwargs={"stride": 2})
    venv = restart_seeds_on_reset(venv, first_seed)
    reference = gym.make("CartPole-v1")
    for _evaluation in range(2):  # every evaluation starts over at the same seeds
        obs = venv.reset()
        for i in range(2):
            np.testing.assert_allclose(obs[i], reference.reset(seed=first_seed + i)[0])
        done_once = np.zeros(2, dtype=bool)
        while not done_once.all():
            obs, _, dones, infos = venv.step(np.zeros(2, dtype=int))
            for i in np.flatnonzero(dones & ~done_once):  # the next episode of env i: seed first + i + 2
                np.testing.assert_allclose(obs[i], reference.reset(seed=first_seed + int(i) + 2)[0])
            done_once |= dones


# ---- hyperparameter files --------------------------------------------------------------------------------------
def test_hyperparameter_files_load():
    configs = {}
    for path in sorted(config_path("d3qn").parent.iterdir()):
        if path.suffix == ".yml":
            configs[path.name] = yaml.safe_load(path.read_text())
        elif path.suffix == ".py":
            scope: dict = {}
            exec(path.read_text(), scope)  # what rl-zoo3 does with -conf file.py
            configs[path.name] = scope["hyperparams"]
    assert len(configs) == 1 + len(AGENTS) - 1 + 3  # the method, the other agents, the three D3QN switches
    main = configs["d3qn.yml"]
    assert {"UAM-v0", "CartPole-v1", "LunarLander-v3"} <= main.keys()
    uam = main["UAM-v0"]
    assert (
        "FusedSectorExtractor" in uam["policy_kwargs"] and "glppm" in uam["policy_kwargs"] and "'fused'" in uam["policy_kwargs"]
    )
    assert "net_arch=[256, 256]" in uam["policy_kwargs"] and uam["n_timesteps"] == 6e5
    assert "is_success" in uam["monitor_kwargs"]
    current = configs["d3qn_ablation_current.py"]["UAM-v0"]
    assert current["policy_kwargs"]["features_extractor_kwargs"] == {"forecaster": "none", "state": "current"}
    assert current["env_kwargs"] == {**uam["env_kwargs"], "forecaster": "none"}  # the baseline reward
    assert configs["d3qn_ablation_dqn.py"]["UAM-v0"]["double_q"] is False
    assert configs["d3qn_ablation_dqn.py"]["UAM-v0"]["dueling"] is False
    assert uam["env_kwargs"]["forecaster"] == AGENTS["glppm-fused"].reward_forecaster  # the method's reward
    states = {
        (
            c["UAM-v0"]["policy_kwargs"]["features_extractor_kwargs"]["state"],
            c["UAM-v0"]["policy_kwargs"]["features_extractor_kwargs"]["forecaster"],
        )
        for name, c in configs.items()
        if name.endswith(".py")
    }
    assert {(spec.state, spec.forecaster) for spec in AGENTS.values() if spec.name != "glppm-fused"} <= states
    varied = ("policy_kwargs", "env_kwargs", "vec_env_wrapper", "double_q", "dueling")
    for name, config in configs.items():
        if name.startswith(("d3qn_ablation", "d3qn_agent")):
            entry = config["UAM-v0"]
            assert {k: v for k, v in entry.items() if k not in varied} == {k: v for k, v in uam.items() if k not in varied}, name
            # the forecast-once wrapper runs the extractor's forecaster, and is dropped where nothing is forecast
            forecaster = entry["policy_kwargs"]["features_extractor_kwargs"]["forecaster"]
            wrappers = entry.get("vec_env_wrapper", [])
            assert wrappers == (
                [] if forecaster == "none" else [{"sb3_uam.features.ForecastSectorsVecEnv": {"forecaster": forecaster}}]
            )


# ---- train, enjoy, record_video on UAM-v0 ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def uam_logs(tmp_path_factory) -> Path:
    cwd = tmp_path_factory.mktemp("uam")
    run_cli(
        "sb3_uam.train", "--algo", "d3qn", "--env", "UAM-v0", "-n", "400", "-f", "logs", "--seed", "3",
        "--eval-freq", "300", "--eval-episodes", "1", "--num-threads", "1", "--env-kwargs", *SMALL_UAM,
        "-params", "learning_starts:200", "buffer_size:2000", "train_freq:8", *UAM_POLICY,
        cwd=cwd,
    )  # fmt: skip
    return cwd


def test_train_writes_model_and_success_rate(uam_logs):
    run = uam_logs / "logs" / "d3qn" / "UAM-v0_1"
    assert (run / "UAM-v0.zip").is_file()
    assert (run / "evaluations.npz").is_file()  # --eval-freq kept its meaning
    with open(run / "0.monitor.csv") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    assert rows, "no episode finished"
    assert {row["is_success"] for row in rows} <= {"True", "False"}


def test_enjoy_without_display(uam_logs):
    result = run_cli("sb3_uam.enjoy", "--env", "UAM-v0", "-f", "logs", "--no-render", "-n", "150", cwd=uam_logs)
    assert "Loading" in result.stdout


def test_record_video_writes_mp4(uam_logs, tmp_path):
    run_cli("sb3_uam.record_video", "--env", "UAM-v0", "-f", "logs", "-n", "4", "-o", str(tmp_path), cwd=uam_logs)
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0


def test_inside_rl_zoo3(uam_logs):
    # the inference loader enjoy and record_video use; rl-zoo3's own objective merging the sampled net_arch into the
    # configured policy_kwargs; the evaluation env on validation seeds
    code = textwrap.dedent(
        """
        import argparse, json
        import gymnasium as gym, numpy as np, torch
        from rl_zoo3.utils import ALGOS
        from sb3_uam.d3qn import D3QN
        from sb3_uam import zoo
        from sb3_uam.zoo.exp_manager import UAMExperimentManager

        zoo.register_for_inference()
        model = ALGOS["d3qn"].load("logs/d3qn/UAM-v0_1/UAM-v0.zip")
        loaded = [type(model.policy.q_net.features_extractor).__name__, type(model).__name__, model.replay_buffer.buffer_size]

        seen = []

        class Recording(D3QN):
            def __init__(self, *args, **kwargs):
                seen.append({k: str(v) for k, v in kwargs["policy_kwargs"].items()})
                super().__init__(*args, **kwargs)

        manager = UAMExperimentManager(
            argparse.Namespace(), "d3qn", "CartPole-v1", "tune_logs", n_timesteps=20, optimize_hyperparameters=True,
            n_trials=1, n_evaluations=1, n_eval_episodes=1, seed=7, no_optim_plots=True, pruner="none", sampler="random",
        )
        ALGOS["d3qn"] = Recording
        manager._hyperparams = {"policy": "MlpPolicy", "learning_starts": 1000,
                                "policy_kwargs": {"net_arch": [8], "activation_fn": torch.nn.ReLU}}
        manager.hyperparameters_optimization()
        env = manager.create_envs(1, eval_env=True)
        first = [env.reset()[0].tolist() for _ in range(2)]
        print(json.dumps({"loaded": loaded, "policy_kwargs": seen, "eval_obs": first}))
        """
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=uam_logs, env=ENV, capture_output=True, text=True, timeout=150)
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["loaded"] == ["FusedSectorExtractor", "D3QN", 1]  # trained with buffer_size 2000
    (policy_kwargs,) = result["policy_kwargs"]
    assert "ReLU" in policy_kwargs["activation_fn"] and policy_kwargs["net_arch"] != "[8]"
    validation_obs = gym.make("CartPole-v1").reset(seed=500_000)[0]
    for obs in result["eval_obs"]:  # the same validation episode at every evaluation
        np.testing.assert_allclose(obs, validation_obs, rtol=1e-6)


def test_console_script_forwards(tmp_path, monkeypatch, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--help"])
    assert exit_info.value.code == 0
    usage = capsys.readouterr().out
    assert all(command in usage for command in ("train", "enjoy", "record-video", "evaluate"))
    monkeypatch.chdir(tmp_path)
    assert cli.main(["evaluate", "straight", "--n", "2", "--no-progress", "--json", "out.json"]) == 0
    assert json.loads((tmp_path / "out.json").read_text())["policy"] == "straight"
    assert "rl_zoo3" not in sys.modules  # evaluate never needs it; nor does anything this file runs in-process


# ---- tuning --------------------------------------------------------------------------------------------------
def test_two_workers_share_one_sqlite_study(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    common = ("-n", "50", "--n-trials", "2", "--storage", storage, "--study-name", "shared")
    # `train -optimize` with 2 trials each, one worker through the console script's forwarding
    workers = [start_worker(tmp_path, *common, "-f", f"logs{i}", "--seed", str(i), via_console_script=i == 0) for i in range(2)]
    for worker in workers:
        output, _ = worker.communicate(timeout=150)
        assert worker.returncode == 0, output[-3000:]
    trials = optuna.load_study(study_name="shared", storage=storage).trials
    assert [t.state for t in trials] == [optuna.trial.TrialState.COMPLETE] * 4
    for i in range(2):
        (report,) = (tmp_path / f"logs{i}" / "d3qn").glob("report_CartPole-v1_2-trials-*.csv")
        with open(report) as f:
            assert {"params_net_width", "params_net_depth", "params_learning_rate"} <= next(csv.DictReader(f)).keys()


def test_killed_worker_trial_is_retried(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    heartbeat = ("--heartbeat-interval", "1", "--grace-period", "3", "--storage", storage, "--study-name", "retry")
    victim = start_worker(tmp_path, *heartbeat, "-n", "10000000", "--n-trials", "1", "-f", "logs0")
    try:
        deadline = time.monotonic() + 90
        running: list = []
        while not running:
            assert time.monotonic() < deadline and victim.poll() is None, "the first worker never started a trial"
            time.sleep(0.5)
            try:
                running = optuna.load_study(study_name="retry", storage=storage).get_trials(
                    states=(optuna.trial.TrialState.RUNNING,)
                )
            except KeyError:  # the study does not exist yet
                pass
        time.sleep(1.5)  # a heartbeat or two
        os.kill(victim.pid, signal.SIGKILL)
        victim.wait(timeout=30)
    finally:
        if victim.poll() is None:
            victim.kill()
        victim.stdout.close()
    time.sleep(3.5)  # past the grace period: the next worker finds the trial stale
    successor = start_worker(tmp_path, *heartbeat, "-n", "100", "--n-trials", "1", "-f", "logs1")
    output, _ = successor.communicate(timeout=150)
    assert successor.returncode == 0, output[-3000:]
    failed, retried = optuna.load_study(study_name="retry", storage=storage).trials
    assert failed.state == optuna.trial.TrialState.FAIL
    assert retried.state == optuna.trial.TrialState.COMPLETE
    retry = getattr(optuna.storages, "RetryHeartbeatStaleTrialCallback", optuna.storages.RetryFailedTrialCallback)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        assert retry.retried_trial_number(retried) == failed.number
    assert retried.params == failed.params
