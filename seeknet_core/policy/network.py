"""The SeekNet policy network {f_human, f_lidar, f_act} (paper, "Embodied Recognition").

- ``f_human``: the masks of the targeted people, resized to ``mask_size`` (244 in the paper),
  current and previous frames stacked as channels, through four 5x5 Conv-BatchNorm-ReLU blocks,
  each followed by 2x2 max-pooling, flattened and projected to ``z_img``.
- ``f_lidar``: three consecutive scans (channels) through two 1x1 convolutions and a 256-unit
  fully connected layer (``z_lidar``).
- ``f_act``: one 128-unit hidden layer over ``[z_img, z_lidar, v_{t-1}, s_g, s_t]`` and a linear
  layer to the action distribution: a softmax over a (v, w) grid (the paper) or a diagonal
  Gaussian (CrowdMove implementations); a value head (own 128-unit layer) for PPO.

The network is a stable-baselines3 ``ActorCriticPolicy``: ``SeekNetFeatures`` holds f_human and
f_lidar and concatenates the robot state; SB3's MLP extractor with ``net_arch = {pi: [128],
vf: [128]}`` and its action/value layers form f_act. The same class trains and runs in the node.

Observation (a ``gymnasium.spaces.Dict``), per robot:

- ``masks``: ``(mask_history * targets_per_robot * 2, S, S) uint8`` in {0, 1}: for each history
  frame (newest first) and each target slot, the visible mask then the amodal mask.
- ``scans``: ``(scan_frames, scan_beams) float32``: ranges / range_max in [0, 1], newest first.
- ``state``: ``(8,) float32``, by ``goal_input``: ``subgoal`` (default, the hierarchical goal):
  ``v_{t-1}`` (v m/s, w rad/s), the subgoal ``subgoal_lookahead`` metres down the known-map
  shortest path in the robot frame (x, y), the remaining path length, the goal in the robot
  frame (x, y) and its straight distance, lengths / ``goal_scale``
  (``planning.subgoal_state``); ``goal`` (the paper's s_g, s_t): ``v_{t-1}``, goal in the
  robot frame (x, y) / ``goal_scale``, robot position relative to the goal (x, y) /
  ``goal_scale``, (cos, sin) of heading (``observation.robot_state``).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from seeknet_core.config import ConfigError, from_dict, help_field, load_json_object, to_dict
from seeknet_core.errors import UserError
from seeknet_core.weights import load_weights

STATE_DIM = 8
MASK_KINDS = 2  # visible mask, amodal mask


@dataclass(frozen=True)
class PolicyConfig:
    """Shape of the policy network and of its action space."""

    mask_size: int = help_field(
        244, "side of the square mask input, pixels (paper: 244; smaller trains faster)"
    )
    mask_history: int = help_field(2, "mask frames stacked: current and previous (paper)")
    targets_per_robot: int = help_field(1, "targeted people whose masks the policy sees")
    human_channels: tuple[int, ...] = help_field(
        (16, 32, 32, 32), "output channels of the four 5x5 Conv-BatchNorm-ReLU blocks"
    )
    z_img_dim: int = help_field(256, "width of the encoded masks z_img")
    scan_frames: int = help_field(3, "consecutive LiDAR scans stacked (paper: 3)")
    scan_beams: int = help_field(
        128, "beams per scan at the policy input (LiDAR min-pooled down to this)"
    )
    lidar_channels: tuple[int, int] = help_field(
        (16, 8), "output channels of the two 1x1 convolutions over the scans"
    )
    z_lidar_dim: int = help_field(256, "width of the LiDAR FC layer z_lidar (paper: 256)")
    hidden: int = help_field(128, "width of the f_act hidden layer (paper: 128)")
    action_head: Literal["categorical", "gaussian"] = help_field(
        "categorical", "softmax over a (v, w) grid (paper) or a diagonal Gaussian"
    )
    v_bins: int = help_field(5, "linear velocities in the grid, evenly over v_limits")
    w_bins: int = help_field(7, "angular velocities in the grid, evenly over w_limits")
    v_limits: tuple[float, float] = help_field((0.0, 1.0), "linear velocity range, m/s (paper)")
    w_limits: tuple[float, float] = help_field(
        (-1.0, 1.0), "angular velocity range, rad/s (paper)"
    )
    goal_scale: float = help_field(10.0, "metres that map to 1.0 in the goal/pose inputs")
    goal_input: Literal["subgoal", "goal"] = help_field(
        "subgoal",
        "s_g: a subgoal down the known-map shortest path plus the remaining path length"
        " (hierarchical, docs/policy.md) or the goal itself (paper)",
    )
    subgoal_lookahead: float = help_field(
        2.5, "distance of the subgoal down the path, metres (goal_input: subgoal)"
    )

    def __post_init__(self) -> None:
        if self.mask_size < 16:
            raise ConfigError(f"mask_size: must be >= 16 (4 poolings), got {self.mask_size}")
        if len(self.human_channels) != 4 or min(self.human_channels) < 1:
            raise ConfigError("human_channels: expected 4 positive channel counts")
        for name in ("mask_history", "targets_per_robot", "scan_frames", "scan_beams"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name}: must be >= 1, got {getattr(self, name)}")
        if self.v_bins < 1 or self.w_bins < 1:
            raise ConfigError("v_bins, w_bins: must be >= 1")
        for name in ("v_limits", "w_limits"):
            low, high = getattr(self, name)
            if not low <= high:
                raise ConfigError(f"{name}: expected low <= high, got {getattr(self, name)}")
        if self.goal_scale <= 0.0:
            raise ConfigError(f"goal_scale: must be > 0, got {self.goal_scale}")
        if self.goal_input not in ("subgoal", "goal"):
            raise ConfigError(f"goal_input: 'subgoal' or 'goal', got {self.goal_input!r}")
        if self.subgoal_lookahead <= 0.0:
            raise ConfigError(f"subgoal_lookahead: must be > 0 m, got {self.subgoal_lookahead}")

    @property
    def mask_channels(self) -> int:
        """Channels of the mask input: history x targets x (visible, amodal)."""
        return self.mask_history * self.targets_per_robot * MASK_KINDS

    def action_grid(self) -> np.ndarray:
        """``(v_bins * w_bins, 2)`` (v m/s, w rad/s) of the categorical head, v-major."""
        v = np.linspace(*self.v_limits, self.v_bins)
        w = np.linspace(*self.w_limits, self.w_bins)
        return np.stack(np.meshgrid(v, w, indexing="ij"), axis=-1).reshape(-1, 2)

    def observation_space(self) -> gym.spaces.Dict:
        """The per-robot observation space described in the module docstring."""
        s = self.mask_size
        return gym.spaces.Dict(
            {
                "masks": gym.spaces.Box(0, 1, (self.mask_channels, s, s), np.uint8),
                "scans": gym.spaces.Box(0.0, 1.0, (self.scan_frames, self.scan_beams), np.float32),
                "state": gym.spaces.Box(-np.inf, np.inf, (STATE_DIM,), np.float32),
            }
        )

    def action_space(self) -> gym.Space:
        """``Discrete(v_bins * w_bins)`` or a ``Box`` over (v, w) limits."""
        if self.action_head == "categorical":
            return gym.spaces.Discrete(self.v_bins * self.w_bins)
        low = np.array([self.v_limits[0], self.w_limits[0]], np.float32)
        high = np.array([self.v_limits[1], self.w_limits[1]], np.float32)
        return gym.spaces.Box(low, high, dtype=np.float32)

    def action_to_velocity(self, action: np.ndarray) -> np.ndarray:
        """Map policy actions to ``(N, 2)`` (v, w) within the limits.

        Args:
            action: ``(N,)`` grid indices (categorical) or ``(N, 2)`` (v, w) (gaussian).
        """
        if self.action_head == "categorical":
            return self.action_grid()[np.asarray(action, dtype=np.int64).reshape(-1)]
        action = np.asarray(action, dtype=np.float64).reshape(-1, 2)
        return np.stack(
            [np.clip(action[:, 0], *self.v_limits), np.clip(action[:, 1], *self.w_limits)], 1
        )


def _conv_block(in_channels: int, out_channels: int) -> nn.Sequential:
    """5x5 Conv (same padding) - BatchNorm - ReLU - 2x2 MaxPool (paper's f_human block).

    The pooling runs before the ReLU: the two commute exactly (ReLU is monotone), and pooling
    first leaves the ReLU a quarter of the pixels. Neither has parameters, so the state dict
    is that of the paper's order.
    """
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel_size=5, padding=2, bias=False),
        nn.BatchNorm2d(out_channels),
        nn.MaxPool2d(2),
        nn.ReLU(inplace=True),
    )


class HumanEncoder(nn.Module):
    """f_human: ``(B, C, S, S)`` masks -> ``(B, z_img_dim)``."""

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        channels = (config.mask_channels, *config.human_channels)
        self.blocks = nn.Sequential(*(_conv_block(a, b) for a, b in itertools.pairwise(channels)))
        side = config.mask_size
        for _ in range(4):
            side //= 2
        self.output_side = side
        self.project = nn.Sequential(
            nn.Flatten(), nn.Linear(channels[-1] * side * side, config.z_img_dim), nn.ReLU()
        )

    def forward(self, masks: torch.Tensor) -> torch.Tensor:
        # Channels-last: PyTorch's CPU convolutions and pooling with these few channels run
        # about 1.5x faster per PPO minibatch in that layout (bench/policy_train_speed.py).
        return self.project(self.blocks(masks.contiguous(memory_format=torch.channels_last)))


class LidarEncoder(nn.Module):
    """f_lidar: ``(B, scan_frames, beams)`` -> ``(B, z_lidar_dim)`` (two 1x1 convs + FC)."""

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        c1, c2 = config.lidar_channels
        self.net = nn.Sequential(
            nn.Conv1d(config.scan_frames, c1, kernel_size=1),
            nn.ReLU(),
            nn.Conv1d(c1, c2, kernel_size=1),
            nn.ReLU(),
            nn.Flatten(),
            nn.Linear(c2 * config.scan_beams, config.z_lidar_dim),
            nn.ReLU(),
        )

    def forward(self, scans: torch.Tensor) -> torch.Tensor:
        return self.net(scans)


class SeekNetFeatures(BaseFeaturesExtractor):
    """``[z_img, z_lidar, state]``: the input of f_act, ``(B, z_img + z_lidar + 8)``."""

    def __init__(self, observation_space: gym.spaces.Dict, config: PolicyConfig) -> None:
        super().__init__(observation_space, config.z_img_dim + config.z_lidar_dim + STATE_DIM)
        self.f_human = HumanEncoder(config)
        self.f_lidar = LidarEncoder(config)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        z_img = self.f_human(observations["masks"].float())
        z_lidar = self.f_lidar(observations["scans"])
        return torch.cat([z_img, z_lidar, observations["state"]], dim=1)


class SeekNetPolicy(ActorCriticPolicy):
    """The actor-critic policy; build it with :func:`build_policy`."""


def policy_kwargs(config: PolicyConfig) -> dict:
    """Keyword arguments of :class:`SeekNetPolicy` for ``config`` (also SB3's policy_kwargs)."""
    return {
        "net_arch": {"pi": [config.hidden], "vf": [config.hidden]},
        "activation_fn": nn.ReLU,
        "features_extractor_class": SeekNetFeatures,
        "features_extractor_kwargs": {"config": config},
        "normalize_images": False,
        # Paper, Implementation Details: RMSProp with eps = 0.00005 (lr set by the trainer).
        "optimizer_class": torch.optim.RMSprop,
        "optimizer_kwargs": {"eps": 5e-5},
    }


def build_policy(config: PolicyConfig, learning_rate: float = 4e-5) -> SeekNetPolicy:
    """A freshly initialised policy for ``config`` (learning rate only matters for training)."""
    return SeekNetPolicy(
        config.observation_space(),
        config.action_space(),
        lambda _: learning_rate,
        **policy_kwargs(config),
    )


def save_policy(policy: SeekNetPolicy, config: PolicyConfig, path: Path, card: dict) -> None:
    """Write the state dict to ``path`` and ``config`` plus ``card`` to ``path.json``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(policy.state_dict(), path)
    meta = {"policy_config": to_dict(config), **card}
    path.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")


def load_policy(path: str | Path) -> tuple[SeekNetPolicy, PolicyConfig, dict]:
    """Load a policy saved by :func:`save_policy`, in evaluation mode.

    Returns:
        The policy, its config and the card (the JSON beside the weights).

    Raises:
        UserError: the weights or their JSON card are missing or do not match.
    """
    path = Path(path)
    card_path = path.with_suffix(".json")
    if not path.is_file():
        raise UserError(f"{path}: no such policy checkpoint")
    if not card_path.is_file():
        raise UserError(f"{card_path}: missing card beside the policy checkpoint")
    card = load_json_object(card_path, "the policy's card")
    config = from_dict(PolicyConfig, card.get("policy_config", {}))
    policy = build_policy(config)
    load_weights(policy, path)
    policy.set_training_mode(False)
    return policy, config, card
