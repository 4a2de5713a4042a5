"""Policy network shapes and parameter counts at the paper's 244x244 mask size."""

import itertools

import numpy as np
import pytest
import torch

from seeknet_core.config import ConfigError
from seeknet_core.errors import UserError
from seeknet_core.policy.network import (
    STATE_DIM,
    HumanEncoder,
    LidarEncoder,
    PolicyConfig,
    build_policy,
    load_policy,
    save_policy,
)

PAPER = PolicyConfig()  # 244 x 244 masks


def conv_block_params(c_in: int, c_out: int) -> int:
    # 5x5 conv without bias (BatchNorm follows) + BatchNorm weight and bias.
    return 25 * c_in * c_out + 2 * c_out


def test_human_encoder_shapes_and_parameter_count_at_244():
    encoder = HumanEncoder(PAPER).eval()
    masks = torch.zeros(2, PAPER.mask_channels, 244, 244)
    assert PAPER.mask_channels == 4  # (current, previous) x (visible, amodal) of one target
    with torch.no_grad():
        feature_map = encoder.blocks(masks)
        z_img = encoder(masks)
    # Four 2x2 max-pools: 244 -> 122 -> 61 -> 30 -> 15.
    assert feature_map.shape == (2, 32, 15, 15)
    assert z_img.shape == (2, 256)
    channels = (4, 16, 32, 32, 32)
    expected = sum(conv_block_params(a, b) for a, b in itertools.pairwise(channels))
    expected += 32 * 15 * 15 * 256 + 256
    assert sum(p.numel() for p in encoder.parameters()) == expected
    assert sum(isinstance(m, torch.nn.BatchNorm2d) for m in encoder.modules()) == 4
    kernels = [m.kernel_size for m in encoder.modules() if isinstance(m, torch.nn.Conv2d)]
    assert kernels == [(5, 5)] * 4


def test_lidar_encoder_is_two_1x1_convs_and_a_256_fc():
    encoder = LidarEncoder(PAPER)
    convs = [m for m in encoder.modules() if isinstance(m, torch.nn.Conv1d)]
    assert [c.kernel_size for c in convs] == [(1,), (1,)]
    assert encoder(torch.zeros(5, 3, PAPER.scan_beams)).shape == (5, 256)
    expected = (3 * 16 + 16) + (16 * 8 + 8) + (8 * PAPER.scan_beams * 256 + 256)
    assert sum(p.numel() for p in encoder.parameters()) == expected


def test_full_policy_at_244_outputs_a_distribution_over_the_grid_and_a_value():
    policy = build_policy(PAPER)
    policy.set_training_mode(False)
    obs = {
        k: torch.as_tensor(np.stack([space.sample() for _ in range(2)]))
        for k, space in PAPER.observation_space().spaces.items()
    }
    with torch.no_grad():
        features = policy.extract_features(obs)
        distribution = policy.get_distribution(obs)
        values = policy.predict_values(obs)
    assert features.shape == (2, 256 + 256 + STATE_DIM)
    assert distribution.distribution.probs.shape == (2, 35)
    assert values.shape == (2, 1)
    # f_act: one 128-unit hidden layer then the action layer; same shape for the value head.
    hidden = 256 + 256 + STATE_DIM
    assert sum(p.numel() for p in policy.mlp_extractor.policy_net.parameters()) == (
        hidden * 128 + 128
    )
    assert sum(p.numel() for p in policy.action_net.parameters()) == 128 * 35 + 35
    assert sum(p.numel() for p in policy.value_net.parameters()) == 128 + 1


def test_action_grid_spans_the_papers_velocity_bounds():
    grid = PAPER.action_grid()
    assert grid.shape == (35, 2)
    assert grid[:, 0].min() == 0.0 and grid[:, 0].max() == 1.0
    assert grid[:, 1].min() == -1.0 and grid[:, 1].max() == 1.0
    np.testing.assert_allclose(PAPER.action_to_velocity(np.array([0, 34])), grid[[0, 34]])


def test_gaussian_head_option():
    config = PolicyConfig(mask_size=32, action_head="gaussian")
    policy = build_policy(config)
    obs = {k: v.sample()[None] for k, v in config.observation_space().spaces.items()}
    action, _ = policy.predict(obs, deterministic=True)
    assert action.shape == (1, 2)
    v, w = config.action_to_velocity(np.array([[2.0, -3.0]]))[0]
    assert (v, w) == (1.0, -1.0)


def test_save_and_load_round_trip(tmp_path):
    config = PolicyConfig(mask_size=32, human_channels=(4, 4, 4, 4))
    policy = build_policy(config)
    save_policy(policy, config, tmp_path / "p.pt", {"seed": 3})
    loaded, loaded_config, card = load_policy(tmp_path / "p.pt")
    assert loaded_config == config and card["seed"] == 3
    obs = {k: v.sample()[None] for k, v in config.observation_space().spaces.items()}
    policy.set_training_mode(False)
    a, _ = policy.predict(obs, deterministic=True)
    b, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(a, b)


def test_damaged_or_mismatched_policy_files_are_one_line_user_errors(tmp_path):
    config = PolicyConfig(mask_size=32, human_channels=(4, 4, 4, 4))
    save_policy(build_policy(config), config, tmp_path / "p.pt", {"seed": 3})
    card = (tmp_path / "p.json").read_text()
    (tmp_path / "random.pt").write_bytes(np.random.default_rng(0).bytes(4096))
    (tmp_path / "random.json").write_text(card)
    with pytest.raises(UserError, match="not a PyTorch weights file"):
        load_policy(tmp_path / "random.pt")
    wider = PolicyConfig(mask_size=32, human_channels=(8, 8, 8, 8))
    save_policy(build_policy(wider), wider, tmp_path / "wide.pt", {})
    (tmp_path / "wide.json").write_text(card)  # a card that does not describe the weights
    with pytest.raises(UserError, match=r"do not fit .*size mismatch.*more\)$") as exc:
        load_policy(tmp_path / "wide.pt")
    assert "\n" not in str(exc.value)
    (tmp_path / "p.json").write_bytes(b"\xff\xfe garbage")
    with pytest.raises(UserError, match=r"not a JSON file \(the policy.s card\)"):
        load_policy(tmp_path / "p.pt")


def test_bad_config_names_the_field():
    with pytest.raises(ConfigError, match="human_channels"):
        PolicyConfig(human_channels=(8, 8))
    with pytest.raises(ConfigError, match="mask_size"):
        PolicyConfig(mask_size=8)
