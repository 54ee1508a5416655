from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import (
    DictReplayBufferSamples,
    GymEnv,
    MaybeCallback,
    ReplayBufferSamples,
    Schedule,
)
from stable_baselines3.dqn import DQN
from stable_baselines3.dqn.policies import DQNPolicy
from torch.nn import functional as F

from sb3_uam.d3qn.policies import CnnPolicy, DuelingDQNPolicy, MlpPolicy, MultiInputPolicy

SelfD3QN = TypeVar("SelfD3QN", bound="D3QN")


class D3QN(DQN):
    """
    Dueling Double Deep Q-Network (D3QN)

    Double DQN paper: https://arxiv.org/abs/1509.06461
    Dueling DQN paper: https://arxiv.org/abs/1511.06581

    Drop-in replacement for SB3's ``DQN``: it accepts the same arguments and behaves the same,
    except that the TD target uses double Q-learning (``double_q=True``): the greedy next action is
    selected by the online network and evaluated by the target network,
    and that the default policies (``"MlpPolicy"``, ``"CnnPolicy"``, ``"MultiInputPolicy"``)
    use a dueling Q-Value network (``dueling=True``).
    With ``double_q=False`` and ``dueling=False``, the update is exactly the one of ``DQN``.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, ...)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: The learning rate, it can be a function
        of the current progress remaining (from 1 to 0)
    :param buffer_size: size of the replay buffer
    :param learning_starts: how many steps of the model to collect transitions for before learning starts
    :param batch_size: Minibatch size for each gradient update
    :param tau: the soft update coefficient ("Polyak update", between 0 and 1) default 1 for hard update
    :param gamma: the discount factor
    :param train_freq: Update the model every ``train_freq`` steps. Alternatively pass a tuple of frequency and unit
        like ``(5, "step")`` or ``(2, "episode")``.
    :param gradient_steps: How many gradient steps to do after each rollout (see ``train_freq``)
        Set to ``-1`` means to do as many gradient steps as steps done in the environment
        during the rollout.
    :param replay_buffer_class: Replay buffer class to use (for instance ``HerReplayBuffer``).
        If ``None``, it will be automatically selected.
    :param replay_buffer_kwargs: Keyword arguments to pass to the replay buffer on creation.
    :param optimize_memory_usage: Enable a memory efficient variant of the replay buffer
        at a cost of more complexity.
        See https://github.com/DLR-RM/stable-baselines3/issues/37#issuecomment-637501195
    :param n_steps: When n_step > 1, uses n-step return (with the NStepReplayBuffer) when updating the Q-value network.
        Note: it is only used when ``replay_buffer_class`` is ``None``, and is not supported for Dict
        observation spaces yet. When passing a custom ``replay_buffer_class``, configure it directly
        with ``replay_buffer_kwargs={"n_steps": ..., "gamma": ...}`` instead.
    :param target_update_interval: update the target network every ``target_update_interval``
        environment steps.
    :param exploration_fraction: fraction of entire training period over which the exploration rate is reduced
    :param exploration_initial_eps: initial value of random action probability
    :param exploration_final_eps: final value of random action probability
    :param max_grad_norm: The maximum value for the gradient clipping
    :param stats_window_size: Window size for the rollout logging, specifying the number of episodes to average
        the reported success rate, mean episode length, and mean reward over
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation.
        The ``dueling`` key is managed by the ``dueling`` argument below: it is added to a copy of
        ``policy_kwargs`` (the dict passed by the user is not modified).
    :param verbose: Verbosity level: 0 for no output, 1 for info messages (such as device or wrappers used), 2 for
        debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run.
        Setting it to auto, the code will be run on the GPU if possible.
    :param double_q: Whether to use the double Q-learning target
        ``r + gamma * Q_target(s', argmax_a Q(s', a))`` instead of DQN's ``r + gamma * max_a Q_target(s', a)``.
    :param dueling: Whether the policy uses a dueling Q-Value network. It is passed to the policy
        as ``policy_kwargs["dueling"]`` and requires a ``DuelingDQNPolicy`` (subclass) as policy,
        which is the case of the ``"MlpPolicy"``, ``"CnnPolicy"`` and ``"MultiInputPolicy"`` aliases.
        If ``policy_kwargs`` already contains a ``dueling`` key, it must be equal to this argument,
        otherwise a ``ValueError`` is raised (for instance, ``policy_kwargs=dict(dueling=False)``
        must be used together with ``dueling=False``).
        A policy class that is not a ``DuelingDQNPolicy`` (e.g. SB3's ``DQNPolicy``) can only be used
        with ``dueling=False`` (a ``ValueError`` is raised otherwise).
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: DQNPolicy

    def __init__(
        self,
        policy: str | type[DQNPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-4,
        buffer_size: int = 1_000_000,  # 1e6
        learning_starts: int = 100,
        batch_size: int = 32,
        tau: float = 1.0,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        target_update_interval: int = 10000,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.05,
        max_grad_norm: float = 10,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        double_q: bool = True,
        dueling: bool = True,
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            target_update_interval=target_update_interval,
            exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps,
            exploration_final_eps=exploration_final_eps,
            max_grad_norm=max_grad_norm,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )

        self.double_q = double_q
        self.dueling = dueling

        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        # Done here rather than in the constructor so that it also applies
        # when loading a model (``load()`` restores ``dueling`` and ``policy_kwargs`` before calling this method)
        self._update_dueling_policy_kwargs()
        super()._setup_model()

    def _update_dueling_policy_kwargs(self) -> None:
        """
        Pass the ``dueling`` switch to the policy through ``policy_kwargs``.

        :raises ValueError: when ``policy_kwargs["dueling"]`` conflicts with ``dueling``
            or when ``dueling=True`` is used with a policy class that is not a ``DuelingDQNPolicy``.
        """
        if "dueling" in self.policy_kwargs and self.policy_kwargs["dueling"] != self.dueling:
            raise ValueError(
                f"Conflicting values for dueling: D3QN(dueling={self.dueling}) but "
                f"policy_kwargs['dueling']={self.policy_kwargs['dueling']}. "
                "Please use the `dueling` argument of D3QN only."
            )
        if issubclass(self.policy_class, DuelingDQNPolicy):
            # Copy to avoid modifying the dict passed by the user
            self.policy_kwargs = {**self.policy_kwargs, "dueling": self.dueling}
        elif self.dueling:
            raise ValueError(
                f"dueling=True requires a policy that is a subclass of DuelingDQNPolicy, not {self.policy_class}. "
                "Use the 'MlpPolicy', 'CnnPolicy' or 'MultiInputPolicy' aliases of D3QN, "
                "or pass dueling=False."
            )

    def _compute_target_q(self, replay_data: ReplayBufferSamples | DictReplayBufferSamples) -> th.Tensor:
        """
        Compute the TD target for a batch of transitions (without gradient).

        With ``double_q=True``: ``r + (1 - done) * discount * Q_target(s', argmax_a Q(s', a))``,
        otherwise DQN's ``r + (1 - done) * discount * max_a Q_target(s', a)``.
        The online network is evaluated in its current mode (training mode during ``train()``).

        :param replay_data: Batch of transitions sampled from the replay buffer
        :return: The target Q-values, of shape ``(batch_size, 1)``
        """
        # For n-step replay, discount factor is gamma**n_steps (when no early termination)
        discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma

        with th.no_grad():
            # Compute the next Q-values using the target network
            next_q_values = self.q_net_target(replay_data.next_observations)
            if self.double_q:
                # Select the greedy action with the online network, evaluate it with the target network
                next_actions = self.q_net(replay_data.next_observations).argmax(dim=1, keepdim=True)
                next_q_values = th.gather(next_q_values, dim=1, index=next_actions)
            else:
                # Follow greedy policy: use the one with the highest value
                next_q_values, _ = next_q_values.max(dim=1)
            # Avoid potential broadcast issue
            next_q_values = next_q_values.reshape(-1, 1)
            # 1-step TD target
            target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
        return target_q_values

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)
        # Update learning rate according to schedule
        self._update_learning_rate(self.policy.optimizer)

        losses = []
        for _ in range(gradient_steps):
            # Sample replay buffer
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]

            target_q_values = self._compute_target_q(replay_data)

            # Get current Q-values estimates
            current_q_values = self.q_net(replay_data.observations)

            # Retrieve the q-values for the actions from the replay buffer
            current_q_values = th.gather(current_q_values, dim=1, index=replay_data.actions.long())

            # Compute Huber loss (less sensitive to outliers)
            loss = F.smooth_l1_loss(current_q_values, target_q_values)
            losses.append(loss.item())

            # Optimize the policy
            self.policy.optimizer.zero_grad()
            loss.backward()
            # Clip gradient norm
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()

        # Increase update counter
        self._n_updates += gradient_steps

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))

    def learn(
        self: SelfD3QN,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "D3QN",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfD3QN:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
