import csv

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.torch_layers import CombinedExtractor, FlattenExtractor, NatureCNN
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import ConstantSchedule
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork

from sb3_uam.d3qn import (
    D3QN,
    CnnPolicy,
    DuelingDQNPolicy,
    DuelingQNetwork,
    MlpPolicy,
    MultiInputPolicy,
)

ENV_ID = "CartPole-v1"
# Small settings so that a few hundred steps are enough to run several gradient steps
FAST_KWARGS = dict(
    learning_starts=50,
    batch_size=32,
    train_freq=1,
    gradient_steps=1,
    learning_rate=1e-3,
    target_update_interval=200,
    exploration_fraction=0.5,
    buffer_size=2_000,
    policy_kwargs=dict(net_arch=[32, 32]),
)


def _random_batch(model: D3QN, batch_size: int = 64, seed: int = 0) -> ReplayBufferSamples:
    rng = np.random.default_rng(seed)
    obs_dim = model.observation_space.shape[0]
    n_actions = int(model.action_space.n)

    def tensor(array: np.ndarray) -> th.Tensor:
        return th.as_tensor(array, dtype=th.float32, device=model.device)

    dones = np.zeros((batch_size, 1))
    dones[::5] = 1.0
    return ReplayBufferSamples(
        observations=tensor(rng.normal(size=(batch_size, obs_dim))),
        actions=th.as_tensor(rng.integers(n_actions, size=(batch_size, 1)), device=model.device),
        next_observations=tensor(rng.normal(size=(batch_size, obs_dim))),
        dones=tensor(dones),
        rewards=tensor(rng.normal(size=(batch_size, 1))),
    )


def _model_with_different_target(**kwargs) -> D3QN:
    model = D3QN("MlpPolicy", ENV_ID, seed=0, **kwargs)
    # Make the target network differ from the online network (they are equal at creation)
    th.manual_seed(123)
    for param in model.q_net_target.parameters():
        param.data.add_(th.randn_like(param))
    return model


def _params(model: DQN) -> dict[str, th.Tensor]:
    return {name: param.detach().clone() for name, param in model.policy.state_dict().items()}


def _assert_params_equal(params_1: dict[str, th.Tensor], params_2: dict[str, th.Tensor]) -> None:
    assert params_1.keys() == params_2.keys()
    for name in params_1:
        assert th.equal(params_1[name], params_2[name]), name


def _params_equal(params_1: dict[str, th.Tensor], params_2: dict[str, th.Tensor]) -> bool:
    return params_1.keys() == params_2.keys() and all(th.equal(params_1[name], params_2[name]) for name in params_1)


def _eval_obs(n: int = 50) -> np.ndarray:
    return np.random.default_rng(42).normal(size=(n, 4)).astype(np.float32)


@pytest.mark.parametrize("dueling", [True, False])
def test_double_q_target_matches_hand_computation(dueling: bool) -> None:
    model = _model_with_different_target(dueling=dueling)
    batch = _random_batch(model)

    with th.no_grad():
        online_next_q = model.q_net(batch.next_observations)
        target_next_q = model.q_net_target(batch.next_observations)
    batch_size = batch.rewards.shape[0]
    expected = th.zeros(batch_size, 1, device=model.device)
    max_target = th.zeros(batch_size, 1, device=model.device)
    for i in range(batch_size):
        best_action = int(th.argmax(online_next_q[i]))
        not_done = 1.0 - float(batch.dones[i, 0])
        expected[i, 0] = batch.rewards[i, 0] + not_done * model.gamma * target_next_q[i, best_action]
        max_target[i, 0] = batch.rewards[i, 0] + not_done * model.gamma * target_next_q[i].max()

    target = model._compute_target_q(batch)
    assert target.shape == (batch_size, 1)
    assert not target.requires_grad
    th.testing.assert_close(target, expected)

    # Terminal transitions: target is the reward only
    done_mask = batch.dones[:, 0] == 1
    th.testing.assert_close(target[done_mask], batch.rewards[done_mask])

    # Differs from DQN's max target exactly where the online and target networks disagree
    disagree = (online_next_q.argmax(dim=1) != target_next_q.argmax(dim=1)) & ~done_mask
    assert disagree.sum() > 0
    assert th.all(target[disagree] < max_target[disagree])
    th.testing.assert_close(target[~disagree], max_target[~disagree])

    # double_q=False gives DQN's max target
    model.double_q = False
    th.testing.assert_close(model._compute_target_q(batch), max_target)


def test_target_uses_n_step_discounts() -> None:
    model = _model_with_different_target()
    batch = _random_batch(model)
    discounts = th.full_like(batch.rewards, model.gamma**3)
    batch = batch._replace(discounts=discounts)
    with th.no_grad():
        next_actions = model.q_net(batch.next_observations).argmax(dim=1, keepdim=True)
        next_q = th.gather(model.q_net_target(batch.next_observations), 1, next_actions)
    expected = batch.rewards + (1 - batch.dones) * discounts * next_q
    th.testing.assert_close(model._compute_target_q(batch), expected)


class _DictObsWrapper(gym.ObservationWrapper):
    """CartPole with a ``Dict`` observation space, to exercise ``MultiInputPolicy`` and ``DictReplayBuffer``."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = spaces.Dict({"state": env.observation_space})

    def observation(self, observation: np.ndarray) -> dict[str, np.ndarray]:
        return {"state": observation}


def test_multi_input_policy_dict_observations() -> None:
    model = D3QN("MultiInputPolicy", _DictObsWrapper(gym.make(ENV_ID)), seed=0, **FAST_KWARGS).learn(100)
    assert isinstance(model.q_net, DuelingQNetwork)
    assert isinstance(model.q_net.features_extractor, CombinedExtractor)
    assert model._n_updates == 50
    batch = model.replay_buffer.sample(16)
    with th.no_grad():
        next_actions = model.q_net(batch.next_observations).argmax(dim=1, keepdim=True)
        next_q = th.gather(model.q_net_target(batch.next_observations), 1, next_actions)
    expected = batch.rewards + (1 - batch.dones) * model.gamma * next_q
    th.testing.assert_close(model._compute_target_q(batch), expected)


def test_dueling_head_identity() -> None:
    model = D3QN("MlpPolicy", ENV_ID, seed=0, policy_kwargs=dict(net_arch=[16], dueling_net_arch=[8]))
    q_net = model.q_net
    assert isinstance(q_net, DuelingQNetwork)
    # The stream hidden layers are used and separate
    assert [m.out_features for m in q_net.value_net if isinstance(m, th.nn.Linear)] == [8, 1]
    assert [m.out_features for m in q_net.advantage_net if isinstance(m, th.nn.Linear)] == [8, 2]

    obs = th.as_tensor(_eval_obs(), device=model.device)
    with th.no_grad():
        q_values = q_net(obs)
        values, advantages = q_net.forward_streams(obs)
    assert q_values.shape == (obs.shape[0], 2)
    assert values.shape == (obs.shape[0], 1)
    th.testing.assert_close(q_values - values, advantages - advantages.mean(dim=1, keepdim=True))
    th.testing.assert_close(q_values.mean(dim=1, keepdim=True), values)
    # Greedy action follows the advantage stream
    assert th.equal(q_net._predict(obs), advantages.argmax(dim=1))


def test_policy_aliases_resolve_to_dueling_classes() -> None:
    assert D3QN.policy_aliases["MlpPolicy"] is MlpPolicy is DuelingDQNPolicy
    assert D3QN.policy_aliases["CnnPolicy"] is CnnPolicy
    assert D3QN.policy_aliases["MultiInputPolicy"] is MultiInputPolicy
    for policy_class in D3QN.policy_aliases.values():
        assert issubclass(policy_class, DuelingDQNPolicy)
    # DQN's own aliases are untouched
    assert DQN.policy_aliases["MlpPolicy"] is DQNPolicy

    model = D3QN("MlpPolicy", ENV_ID)
    assert type(model.policy) is DuelingDQNPolicy
    assert isinstance(model.q_net, DuelingQNetwork) and isinstance(model.q_net_target, DuelingQNetwork)
    assert isinstance(model.q_net.features_extractor, FlattenExtractor)

    lr_schedule = ConstantSchedule(1e-3)
    action_space = spaces.Discrete(3)
    image_space = spaces.Box(0, 255, shape=(3, 36, 36), dtype=np.uint8)
    cnn_policy = CnnPolicy(image_space, action_space, lr_schedule)
    assert isinstance(cnn_policy.q_net, DuelingQNetwork)
    assert isinstance(cnn_policy.q_net.features_extractor, NatureCNN)
    dict_space = spaces.Dict({"image": image_space, "vec": spaces.Box(-1, 1, shape=(4,))})
    multi_policy = MultiInputPolicy(dict_space, action_space, lr_schedule)
    assert isinstance(multi_policy.q_net, DuelingQNetwork)
    assert isinstance(multi_policy.q_net.features_extractor, CombinedExtractor)
    obs = {"image": th.zeros(2, 3, 36, 36), "vec": th.zeros(2, 4)}
    assert multi_policy.q_net(obs).shape == (2, 3)


def test_dueling_switch_and_conflicts() -> None:
    policy_kwargs = dict(net_arch=[32])
    model = D3QN("MlpPolicy", ENV_ID, dueling=False, policy_kwargs=policy_kwargs)
    # Exactly SB3's plain Q-Network
    assert type(model.q_net) is QNetwork and type(model.q_net_target) is QNetwork
    assert model.policy_kwargs == dict(net_arch=[32], dueling=False)
    # The user's dict is not modified
    assert policy_kwargs == dict(net_arch=[32])

    # Consistent values are accepted
    model = D3QN("MlpPolicy", ENV_ID, dueling=True, policy_kwargs=dict(dueling=True))
    assert isinstance(model.q_net, DuelingQNetwork)
    # Conflicting values raise
    with pytest.raises(ValueError, match="Conflicting values for dueling"):
        D3QN("MlpPolicy", ENV_ID, policy_kwargs=dict(dueling=False))
    # SB3's DQN policy can only be used without dueling
    with pytest.raises(ValueError, match="DuelingDQNPolicy"):
        D3QN(DQNPolicy, ENV_ID)
    model = D3QN(DQNPolicy, ENV_ID, dueling=False)
    assert type(model.policy) is DQNPolicy
    assert "dueling" not in model.policy_kwargs


def test_switches_off_equals_dqn_bit_for_bit() -> None:
    n_steps = 400
    dqn = DQN("MlpPolicy", ENV_ID, seed=7, **FAST_KWARGS).learn(n_steps)
    d3qn = D3QN("MlpPolicy", ENV_ID, seed=7, double_q=False, dueling=False, **FAST_KWARGS).learn(n_steps)
    assert d3qn._n_updates == dqn._n_updates > 50
    dqn_params, d3qn_params = _params(dqn), _params(d3qn)
    _assert_params_equal(dqn_params, d3qn_params)
    # Optimizer states (Adam moments) match as well
    for state_dqn, state_d3qn in zip(
        dqn.policy.optimizer.state_dict()["state"].values(),
        d3qn.policy.optimizer.state_dict()["state"].values(),
        strict=True,
    ):
        assert th.equal(state_dqn["exp_avg"], state_d3qn["exp_avg"])
        assert th.equal(state_dqn["exp_avg_sq"], state_d3qn["exp_avg_sq"])
    np.testing.assert_array_equal(dqn.replay_buffer.observations, d3qn.replay_buffer.observations)

    # Sanity check: the double-Q switch alone changes the update
    double = D3QN("MlpPolicy", ENV_ID, seed=7, double_q=True, dueling=False, **FAST_KWARGS).learn(n_steps)
    assert not _params_equal(dqn_params, _params(double))


def test_seeded_determinism() -> None:
    runs = [D3QN("MlpPolicy", ENV_ID, seed=seed, **FAST_KWARGS).learn(300) for seed in (3, 3, 4)]
    params = [_params(model) for model in runs]
    _assert_params_equal(params[0], params[1])
    assert not _params_equal(params[0], params[2])
    obs = _eval_obs()
    np.testing.assert_array_equal(runs[0].predict(obs, deterministic=True)[0], runs[1].predict(obs, deterministic=True)[0])


def test_save_load_round_trip(tmp_path) -> None:
    model = D3QN("MlpPolicy", ENV_ID, seed=0, **FAST_KWARGS).learn(200)
    # Non-default switches on a second model
    plain = D3QN("MlpPolicy", ENV_ID, seed=0, double_q=False, dueling=False, **FAST_KWARGS).learn(200)
    obs = _eval_obs()

    for original in (model, plain):
        path = tmp_path / f"d3qn_{original.dueling}.zip"
        original.save(path)
        loaded = D3QN.load(path, env=gym.make(ENV_ID))
        assert loaded.double_q == original.double_q
        assert loaded.dueling == original.dueling
        assert type(loaded.policy) is DuelingDQNPolicy
        assert type(loaded.q_net) is type(original.q_net)
        assert loaded.policy_kwargs == original.policy_kwargs
        _assert_params_equal(_params(original), _params(loaded))
        np.testing.assert_array_equal(original.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
        # Training can continue after loading
        n_updates = loaded._n_updates
        loaded.learn(100, reset_num_timesteps=False)
        assert loaded._n_updates > n_updates
        assert loaded.num_timesteps == original.num_timesteps + 100


def test_load_dqn_model_as_d3qn(tmp_path) -> None:
    dqn = DQN("MlpPolicy", ENV_ID, seed=0, **FAST_KWARGS).learn(100)
    dqn.save(tmp_path / "dqn.zip")
    # A DQN policy has no dueling head: it must be loaded with dueling=False
    with pytest.raises(ValueError, match="DuelingDQNPolicy"):
        D3QN.load(tmp_path / "dqn.zip")
    loaded = D3QN.load(tmp_path / "dqn.zip", env=gym.make(ENV_ID), dueling=False, double_q=False)
    assert type(loaded.policy) is DQNPolicy
    _assert_params_equal(_params(dqn), _params(loaded))
    obs = _eval_obs()
    np.testing.assert_array_equal(dqn.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    loaded.learn(50, reset_num_timesteps=False)
    assert loaded.num_timesteps == 150


def test_policy_save_load(tmp_path) -> None:
    policy_kwargs = dict(net_arch=[32], dueling_net_arch=[16], activation_fn=th.nn.Tanh)
    model = D3QN("MlpPolicy", ENV_ID, seed=0, **{**FAST_KWARGS, "policy_kwargs": policy_kwargs}).learn(200)
    path = tmp_path / "policy.pkl"
    model.policy.save(path)
    policy = DuelingDQNPolicy.load(path, device=model.device)
    assert policy.dueling is True
    assert policy.dueling_net_arch == [16]
    assert isinstance(policy.q_net, DuelingQNetwork)
    assert policy.q_net.activation_fn is th.nn.Tanh
    assert [m.out_features for m in policy.q_net.value_net if isinstance(m, th.nn.Linear)] == [16, 1]
    obs = _eval_obs()
    np.testing.assert_array_equal(model.policy.predict(obs, deterministic=True)[0], policy.predict(obs, deterministic=True)[0])
    with th.no_grad():
        obs_tensor = th.as_tensor(obs, device=model.device)
        th.testing.assert_close(model.q_net(obs_tensor), policy.q_net(obs_tensor), rtol=0, atol=0)

    # Non-dueling policy round trip
    plain = D3QN("MlpPolicy", ENV_ID, seed=0, dueling=False)
    plain.policy.save(tmp_path / "plain.pkl")
    plain_policy = DuelingDQNPolicy.load(tmp_path / "plain.pkl")
    assert plain_policy.dueling is False
    assert type(plain_policy.q_net) is QNetwork


def test_replay_buffer_save_load(tmp_path) -> None:
    model = D3QN("MlpPolicy", ENV_ID, seed=0, **FAST_KWARGS).learn(150)
    path = tmp_path / "replay_buffer.pkl"
    model.save_replay_buffer(path)
    new_model = D3QN("MlpPolicy", ENV_ID, seed=1, **{**FAST_KWARGS, "learning_starts": 0})
    assert new_model.replay_buffer.size() == 0
    new_model.load_replay_buffer(path)
    assert isinstance(new_model.replay_buffer, ReplayBuffer)
    assert new_model.replay_buffer.size() == model.replay_buffer.size() == 150
    np.testing.assert_array_equal(new_model.replay_buffer.observations, model.replay_buffer.observations)
    np.testing.assert_array_equal(new_model.replay_buffer.rewards, model.replay_buffer.rewards)
    # Training can start directly from the loaded buffer
    new_model.learn(8)
    assert new_model._n_updates > 0


def test_multi_env_and_set_env() -> None:
    env = DummyVecEnv([lambda: gym.make(ENV_ID)] * 2)
    model = D3QN("MlpPolicy", env, seed=0, **FAST_KWARGS).learn(200)
    assert model.n_envs == 2
    assert model.num_timesteps == 200
    assert model._n_updates > 0
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape == (2,)

    new_env = DummyVecEnv([lambda: gym.make(ENV_ID)] * 2)
    model.set_env(new_env)
    assert model.get_env() is new_env
    n_updates = model._n_updates
    model.learn(100, reset_num_timesteps=False)
    assert model.num_timesteps == 300
    assert model._n_updates > n_updates


class _SuccessWrapper(gym.Wrapper):
    """Reports ``is_success`` at the end of each episode (success: episode of at least 15 steps)."""

    def reset(self, **kwargs):
        self._length = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._length += 1
        if terminated or truncated:
            info["is_success"] = self._length >= 15
        return obs, reward, terminated, truncated, info


class _CountingCallback(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.n_steps = 0
        self.n_rollout_ends = 0
        self.saw_success = False

    def _on_step(self) -> bool:
        self.n_steps += 1
        self.saw_success = self.saw_success or any("is_success" in info for info in self.locals["infos"])
        return True

    def _on_rollout_end(self) -> None:
        self.n_rollout_ends += 1


def test_learn_with_callback_and_success_logging(tmp_path) -> None:
    env = Monitor(_SuccessWrapper(gym.make(ENV_ID)), str(tmp_path / "monitor"))
    model = D3QN("MlpPolicy", env, seed=0, **FAST_KWARGS)
    model.set_logger(configure(str(tmp_path / "logs"), ["csv"]))
    counter = _CountingCallback()
    eval_callback = EvalCallback(
        Monitor(_SuccessWrapper(gym.make(ENV_ID))),
        n_eval_episodes=2,
        eval_freq=100,
        log_path=str(tmp_path / "eval"),
        verbose=0,
    )
    model.learn(300, callback=CallbackList([counter, eval_callback]), log_interval=1)

    assert counter.n_steps == 300
    assert counter.n_rollout_ends > 0
    assert counter.saw_success
    assert len(model.ep_success_buffer) > 0
    assert len(eval_callback.evaluations_timesteps) == 3
    assert len(eval_callback.evaluations_successes) == 3
    evaluations = np.load(tmp_path / "eval" / "evaluations.npz")
    np.testing.assert_array_equal(evaluations["timesteps"], [100, 200, 300])
    assert evaluations["successes"].shape == (3, 2)

    with open(tmp_path / "logs" / "progress.csv") as file:
        rows = list(csv.DictReader(file))
    assert len(rows) > 0
    assert "rollout/success_rate" in rows[0]
    success_rates = [float(row["rollout/success_rate"]) for row in rows if row["rollout/success_rate"]]
    assert len(success_rates) > 0 and all(0.0 <= rate <= 1.0 for rate in success_rates)
    losses = [float(row["train/loss"]) for row in rows if row.get("train/loss")]
    assert len(losses) > 0 and all(np.isfinite(losses))
    n_updates = [int(float(row["train/n_updates"])) for row in rows if row.get("train/n_updates")]
    assert n_updates[-1] <= model._n_updates
    assert (tmp_path / "monitor.monitor.csv").exists()
