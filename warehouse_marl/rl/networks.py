"""Networks for the paper's DQN: the Table 1 encoder, a compact CPU encoder, and a dueling quantile head.

Two convolutional encoders (SB3 features extractors) read the dispatching-agent
image, ``(4, 110, 110)`` uint8 in 0..255, channels first. SB3 divides image
observations by 255 before the encoder (``normalize_images=True``), so the
encoders see floats in [0, 1].

- ``paper``, :class:`PaperCNN`: exactly the paper's Table 1. Five convolutions
  (16 6x6/2, 32 5x5/2, 64 5x5/2, 64 3x3/1, 64 3x3/1, ReLU, no padding) take
  110 -> 53 -> 25 -> 11 -> 9 -> 7, so the encoder yields 7 x 7 x 64 = 3136
  features; each head stream then has a 3136 x 1408 hidden layer (ReLU). (The
  table's input "110 x 100" is a typo: only 110 x 110 gives 7 x 7.)
- ``compact``, :class:`CompactCNN` (ours, not the paper's): a stride-4 first
  convolution, 16 8x8/4, 32 4x4/2, 64 3x3/2 takes 110 -> 26 -> 12 -> 5, so
  1600 features, about 31k convolution weights, and 256 hidden units per
  stream. It exists because a forward-backward pass of batch 32 through the
  Table 1 net costs about 7x more on 2 CPU cores (``benchmarks/train_speed.py``).

The head, :class:`DuelingQuantileNetwork`, has a value stream ``V`` (N
quantiles) and an advantage stream ``A`` (N quantiles per action) over the
shared encoder, combined per quantile as ``Q = V + A - mean_a A`` (Wang et al.
2016, paper eq. 3). It subclasses sb3-contrib's ``QuantileNetwork``: the parent's
``quantile_net`` MLP is the advantage stream, a second MLP of the same hidden
sizes is the value stream. With ``dueling=False`` it is exactly the parent.
:class:`DuelingQRDQNPolicy` is the QR-DQN policy that builds it; it can be
passed to ``sb3_contrib.QRDQN`` directly.

The paper's table lists the value stream's output as 1408 x 1 (one value for a
scalar Q); with a distributional head the value stream has one output per
quantile, 1408 x N, so that V shifts each quantile of every action.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch as th
from gymnasium import spaces
from sb3_contrib.qrdqn.policies import QRDQNPolicy, QuantileNetwork
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

__all__ = [
    "ARCHITECTURES",
    "Architecture",
    "CompactCNN",
    "DuelingQRDQNPolicy",
    "DuelingQuantileNetwork",
    "PaperCNN",
    "dueling_combine",
]


def _check_image_space(observation_space: spaces.Space, who: str) -> tuple[int, int, int]:
    """Return ``(channels, height, width)`` of a channels-first image Box, or raise a ValueError."""
    if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 3:
        raise ValueError(
            f"{who}: observation_space must be a 3-D Box (channels, height, width), got {observation_space}"
        )
    channels, height, width = (int(n) for n in observation_space.shape)
    return channels, height, width


class _ConvEncoder(BaseFeaturesExtractor):
    """A plain stack of ReLU convolutions (no padding) followed by a flatten.

    Args:
        observation_space: A channels-first image Box, ``(C, H, W)``.
        layers: ``(out_channels, kernel, stride)`` per convolution.
    """

    def __init__(self, observation_space: spaces.Space, layers: tuple[tuple[int, int, int], ...]) -> None:
        channels, height, width = _check_image_space(observation_space, type(self).__name__)
        modules: list[nn.Module] = []
        in_channels = channels
        size_h, size_w = height, width
        for out_channels, kernel, stride in layers:
            size_h, size_w = (size_h - kernel) // stride + 1, (size_w - kernel) // stride + 1
            if size_h < 1 or size_w < 1:
                raise ValueError(
                    f"{type(self).__name__}: observation_space shape {observation_space.shape} is too small "
                    f"for its convolutions {layers}"
                )
            modules += [nn.Conv2d(in_channels, out_channels, kernel_size=kernel, stride=stride), nn.ReLU()]
            in_channels = out_channels
        super().__init__(observation_space, features_dim=in_channels * size_h * size_w)
        self.output_shape = (in_channels, size_h, size_w)
        self.cnn = nn.Sequential(*modules, nn.Flatten())

    def forward(self, observations: th.Tensor) -> th.Tensor:
        """Encode a batch ``(B, C, H, W)`` of [0, 1] floats into ``(B, features_dim)`` features."""
        return self.cnn(observations)


class PaperCNN(_ConvEncoder):
    """The paper's Table 1 encoder: 5 ReLU convolutions, 3136 features from a 4 x 110 x 110 input.

    Conv1 16 6x6 stride 2, Conv2 32 5x5/2, Conv3 64 5x5/2, Conv4 64 3x3/1,
    Conv5 64 3x3/1, no padding: 110 -> 53 -> 25 -> 11 -> 9 -> 7, and
    7 x 7 x 64 = 3136. Each head stream adds a 3136 x 1408 hidden layer
    (``default_net_arch``).

    Args:
        observation_space: A channels-first image Box; Table 1 is ``(4, 110, 110)``.
    """

    LAYERS = ((16, 6, 2), (32, 5, 2), (64, 5, 2), (64, 3, 1), (64, 3, 1))
    default_net_arch = (1408,)

    def __init__(self, observation_space: spaces.Space) -> None:
        super().__init__(observation_space, self.LAYERS)


class CompactCNN(_ConvEncoder):
    """Our smaller encoder for CPU training (not the paper's): 3 ReLU convolutions, 1600 features.

    16 8x8 stride 4, 32 4x4/2, 64 3x3/2, no padding: 110 -> 26 -> 12 -> 5, so
    5 x 5 x 64 = 1600 features from about 31k convolution weights; each head
    stream adds 256 hidden units (``default_net_arch``). The stride-4 first
    layer does most of the downsampling in one cheap step.

    Args:
        observation_space: A channels-first image Box, e.g. ``(4, 110, 110)``.
    """

    LAYERS = ((16, 8, 4), (32, 4, 2), (64, 3, 2))
    default_net_arch = (256,)

    def __init__(self, observation_space: spaces.Space) -> None:
        super().__init__(observation_space, self.LAYERS)


@dataclass(frozen=True)
class Architecture:
    """A named encoder plus its hidden layer sizes per head stream.

    Attributes:
        name: The registry key (``"paper"`` or ``"compact"``).
        features_extractor_class: The SB3 features extractor.
        net_arch: Hidden units per stream after the encoder.
        description: One line for docs and configs.
    """

    name: str
    features_extractor_class: type[BaseFeaturesExtractor]
    net_arch: tuple[int, ...]
    description: str

    def __post_init__(self) -> None:
        if not self.net_arch or any(int(n) < 1 for n in self.net_arch):
            raise ValueError(f"net_arch must be a non-empty tuple of positive sizes, got {self.net_arch}")


ARCHITECTURES: dict[str, Architecture] = {
    "paper": Architecture(
        "paper", PaperCNN, PaperCNN.default_net_arch,
        "the paper's Table 1: 5 convs (3136 features), 1408 hidden units per stream",
    ),
    "compact": Architecture(
        "compact", CompactCNN, CompactCNN.default_net_arch,
        "ours, for CPU training: 3 convs with a stride-4 first layer (1600 features), 256 hidden units per stream",
    ),
}


def dueling_combine(values: th.Tensor, advantages: th.Tensor) -> th.Tensor:
    """Combine value and advantage quantiles: ``Q = V + A - mean_a A``, per quantile.

    Args:
        values: ``(B, N, 1)`` value quantiles.
        advantages: ``(B, N, A)`` advantage quantiles per action.

    Returns:
        ``(B, N, A)`` quantiles of Q. Subtracting the mean advantage makes V and
        A identifiable (Wang et al. 2016), as in the paper's eq. (3).
    """
    return values + advantages - advantages.mean(dim=2, keepdim=True)


class DuelingQuantileNetwork(QuantileNetwork):
    """A quantile network with a value and an advantage stream over a shared encoder.

    The parent's ``quantile_net`` (features -> ``net_arch`` -> ``A * N``) is the
    advantage stream; ``value_net`` (features -> ``net_arch`` -> ``N``) is the
    value stream. ``forward`` returns ``(B, N, A)`` quantiles like the parent, so
    QR-DQN's training and greedy action code work unchanged.

    Args:
        observation_space: The observation space.
        action_space: A Discrete action space.
        features_extractor: The (not shared) encoder.
        features_dim: Its output size.
        n_quantiles: Quantiles per action, N.
        net_arch: Hidden layer sizes of each stream.
        activation_fn: Activation between layers.
        normalize_images: Divide uint8 images by 255 before the encoder.
        dueling: Two streams combined as ``V + A - mean(A)``; False gives the
            plain single-stream QR-DQN head.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        n_quantiles: int = 200,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        dueling: bool = True,
    ) -> None:
        super().__init__(
            observation_space, action_space, features_extractor, features_dim,
            n_quantiles=n_quantiles, net_arch=net_arch, activation_fn=activation_fn,
            normalize_images=normalize_images,
        )
        self.dueling = bool(dueling)
        self.value_net: nn.Module | None = None
        if self.dueling:
            self.value_net = nn.Sequential(*create_mlp(features_dim, n_quantiles, self.net_arch, activation_fn))

    @property
    def advantage_net(self) -> nn.Module:
        """The advantage stream (the parent's ``quantile_net``; the whole head when not dueling)."""
        return self.quantile_net

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        """Quantiles ``(B, N, A)`` of each action's return."""
        features = self.extract_features(obs, self.features_extractor)
        num_actions = int(self.action_space.n)
        advantages = self.quantile_net(features).view(-1, self.n_quantiles, num_actions)
        if self.value_net is None:
            return advantages
        values = self.value_net(features).view(-1, self.n_quantiles, 1)
        return dueling_combine(values, advantages)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["dueling"] = self.dueling
        return data


class DuelingQRDQNPolicy(QRDQNPolicy):
    """QR-DQN policy with the dueling quantile head; defaults are the paper's Table 1 net.

    Use it as ``QRDQN(DuelingQRDQNPolicy, env)`` or through
    :func:`warehouse_marl.rl.make_model`. With no ``net_arch`` given, the hidden
    sizes come from the encoder's ``default_net_arch`` (1408 for
    :class:`PaperCNN`, 256 for :class:`CompactCNN`), else SB3's ``[64, 64]``.

    Args:
        observation_space: The observation space (a channels-first uint8 image).
        action_space: A Discrete action space.
        lr_schedule: Learning rate schedule.
        n_quantiles: Quantiles per action, N. 51 by default: Rainbow's atom
            count, which the paper builds on without stating its own.
        net_arch: Hidden sizes per stream (None: the encoder's default).
        activation_fn: Activation between layers (ReLU as in the paper).
        features_extractor_class: The encoder (Table 1 by default).
        features_extractor_kwargs: Keyword arguments for the encoder.
        normalize_images: Divide uint8 images by 255.
        optimizer_class: Optimizer (Adam).
        optimizer_kwargs: Optimizer keyword arguments besides the learning rate.
        dueling: Value and advantage streams (True) or a single stream.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        n_quantiles: int = 51,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = PaperCNN,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        dueling: bool = True,
    ) -> None:
        if int(n_quantiles) < 1:
            raise ValueError(f"n_quantiles must be >= 1, got {n_quantiles}")
        if net_arch is None:
            net_arch = list(getattr(features_extractor_class, "default_net_arch", (64, 64)))
        # Read by make_quantile_net(), which the parent's __init__ calls through _build().
        self.dueling = bool(dueling)
        super().__init__(
            observation_space, action_space, lr_schedule,
            n_quantiles=n_quantiles, net_arch=list(net_arch), activation_fn=activation_fn,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs, normalize_images=normalize_images,
            optimizer_class=optimizer_class, optimizer_kwargs=optimizer_kwargs,
        )

    def make_quantile_net(self) -> DuelingQuantileNetwork:
        """Build one (online or target) network with its own encoder."""
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return DuelingQuantileNetwork(**net_args, dueling=self.dueling).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["dueling"] = self.dueling
        return data
