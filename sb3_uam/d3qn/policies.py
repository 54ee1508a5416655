from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    NatureCNN,
    create_mlp,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork
from torch import nn


class DuelingQNetwork(QNetwork):
    """
    Dueling Action-Value (Q-Value) network for D3QN.

    Paper: https://arxiv.org/abs/1511.06581

    The features extracted from the observation go through a shared MLP (``net_arch``),
    then through two separate streams: a value stream that outputs a single scalar ``V(s)``
    and an advantage stream that outputs one value ``A(s, a)`` per action.
    They are aggregated as ``Q(s, a) = V(s) + A(s, a) - mean_a' A(s, a')``,
    so that ``V(s)`` is the mean of ``Q(s, .)`` over the actions.

    :param observation_space: Observation space
    :param action_space: Action space
    :param features_extractor: Network to extract features
        (a CNN when using images, a nn.Flatten() layer otherwise)
    :param features_dim: Number of features
    :param net_arch: The specification of the shared network (between the features extractor
        and the two streams), it represents the number of units per layer.
        Defaults to ``[64, 64]``.
    :param activation_fn: Activation function
    :param normalize_images: Whether to normalize images or not,
         dividing by 255.0 (True by default)
    :param dueling_net_arch: The hidden layers of each of the value and advantage streams
        (each stream gets its own copy of these layers).
        Defaults to ``[]``: each stream is a single linear layer on top of the shared network.
    """

    action_space: spaces.Discrete

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        dueling_net_arch: list[int] | None = None,
    ) -> None:
        # Skip ``QNetwork.__init__()`` on purpose: it would build a plain Q-Value head
        # (extra parameters and extra calls to the random number generator) that is not used here.
        BasePolicy.__init__(
            self,
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )

        if net_arch is None:
            net_arch = [64, 64]
        if dueling_net_arch is None:
            dueling_net_arch = []

        self.net_arch = net_arch
        self.dueling_net_arch = dueling_net_arch
        self.activation_fn = activation_fn
        self.features_dim = features_dim
        action_dim = int(self.action_space.n)  # number of actions
        # Shared layers (no output layer)
        self.shared_net = nn.Sequential(*create_mlp(self.features_dim, -1, self.net_arch, self.activation_fn))
        self.latent_dim = self.net_arch[-1] if len(self.net_arch) > 0 else self.features_dim
        # Value stream V(s) and advantage stream A(s, a)
        self.value_net = nn.Sequential(*create_mlp(self.latent_dim, 1, self.dueling_net_arch, self.activation_fn))
        self.advantage_net = nn.Sequential(*create_mlp(self.latent_dim, action_dim, self.dueling_net_arch, self.activation_fn))

    def forward_streams(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """
        Compute the value and the (non-centered) advantage streams.

        :param obs: Observation
        :return: The state value, of shape ``(batch_size, 1)``,
            and the advantage of each action, of shape ``(batch_size, n_actions)``.
        """
        latent = self.shared_net(self.extract_features(obs, self.features_extractor))
        return self.value_net(latent), self.advantage_net(latent)

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        """
        Predict the q-values.

        :param obs: Observation
        :return: The estimated Q-Value for each action,
            ``Q(s, a) = V(s) + A(s, a) - mean_a' A(s, a')``.
        """
        values, advantages = self.forward_streams(obs)
        return values + advantages - advantages.mean(dim=1, keepdim=True)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()

        data.update(dict(dueling_net_arch=self.dueling_net_arch))
        return data


class DuelingDQNPolicy(DQNPolicy):
    """
    Policy class with a dueling Q-Value Net and target net for D3QN

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule (could be constant)
    :param net_arch: The specification of the shared network (with ``dueling=True``)
        or of the whole Q-Value network (with ``dueling=False``).
    :param activation_fn: Activation function
    :param features_extractor_class: Features extractor to use.
    :param features_extractor_kwargs: Keyword arguments
        to pass to the features extractor.
    :param normalize_images: Whether to normalize images or not,
         dividing by 255.0 (True by default)
    :param optimizer_class: The optimizer to use,
        ``th.optim.Adam`` by default
    :param optimizer_kwargs: Additional keyword arguments,
        excluding the learning rate, to pass to the optimizer
    :param dueling: Whether to use a dueling architecture (``DuelingQNetwork``).
        If ``False``, the Q-Value networks are SB3's plain ``QNetwork``,
        exactly as with ``stable_baselines3.dqn.DQNPolicy``.
    :param dueling_net_arch: The hidden layers of each of the value and advantage streams
        (only used with ``dueling=True``). Defaults to ``[]``.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        dueling: bool = True,
        dueling_net_arch: list[int] | None = None,
    ) -> None:
        # Must be set before calling the parent constructor, which builds the networks
        # (``_build()`` -> ``make_q_net()``)
        self.dueling = dueling
        self.dueling_net_arch = dueling_net_arch
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
        )

    def make_q_net(self) -> QNetwork:
        if not self.dueling:
            return super().make_q_net()
        # Make sure we always have separate networks for features extractors etc
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return DuelingQNetwork(**net_args, dueling_net_arch=self.dueling_net_arch).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()

        data.update(
            dict(
                dueling=self.dueling,
                dueling_net_arch=self.dueling_net_arch,
            )
        )
        return data


MlpPolicy = DuelingDQNPolicy


class CnnPolicy(DuelingDQNPolicy):
    """
    Policy class for D3QN when using images as input.

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule (could be constant)
    :param net_arch: The specification of the shared network (with ``dueling=True``)
        or of the whole Q-Value network (with ``dueling=False``).
    :param activation_fn: Activation function
    :param features_extractor_class: Features extractor to use.
    :param features_extractor_kwargs: Keyword arguments
        to pass to the features extractor.
    :param normalize_images: Whether to normalize images or not,
         dividing by 255.0 (True by default)
    :param optimizer_class: The optimizer to use,
        ``th.optim.Adam`` by default
    :param optimizer_kwargs: Additional keyword arguments,
        excluding the learning rate, to pass to the optimizer
    :param dueling: Whether to use a dueling architecture (``DuelingQNetwork``).
    :param dueling_net_arch: The hidden layers of each of the value and advantage streams
        (only used with ``dueling=True``). Defaults to ``[]``.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = NatureCNN,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        dueling: bool = True,
        dueling_net_arch: list[int] | None = None,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
            dueling,
            dueling_net_arch,
        )


class MultiInputPolicy(DuelingDQNPolicy):
    """
    Policy class for D3QN when using dict observations as input.

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule (could be constant)
    :param net_arch: The specification of the shared network (with ``dueling=True``)
        or of the whole Q-Value network (with ``dueling=False``).
    :param activation_fn: Activation function
    :param features_extractor_class: Features extractor to use.
    :param features_extractor_kwargs: Keyword arguments
        to pass to the features extractor.
    :param normalize_images: Whether to normalize images or not,
         dividing by 255.0 (True by default)
    :param optimizer_class: The optimizer to use,
        ``th.optim.Adam`` by default
    :param optimizer_kwargs: Additional keyword arguments,
        excluding the learning rate, to pass to the optimizer
    :param dueling: Whether to use a dueling architecture (``DuelingQNetwork``).
    :param dueling_net_arch: The hidden layers of each of the value and advantage streams
        (only used with ``dueling=True``). Defaults to ``[]``.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        dueling: bool = True,
        dueling_net_arch: list[int] | None = None,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
            dueling,
            dueling_net_arch,
        )
