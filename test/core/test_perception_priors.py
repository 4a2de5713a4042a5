"""d_change, k-means priors under it, prior matching, and the receptive-field rule."""

import math

import numpy as np
import pytest

from seeknet_core.errors import UserError
from seeknet_core.perception.model import (
    Box2PixNet,
    NetworkConfig,
    anchor_boxes,
    assign_priors_to_levels,
    decode_boxes,
    encode_boxes,
    receptive_field,
)
from seeknet_core.perception.priors import (
    d_change,
    kmeans_priors,
    load_priors,
    match_priors,
    save_priors,
)


def test_d_change_hand_computed():
    prior = np.array([[0.0, 0.0, 10.0, 20.0]])
    gt = np.array([[1.0, 2.0, 11.0, 24.0]])  # w_GT = 10, h_GT = 22
    # dx_tl = 1, dy_tl = 2, dx_br = 1, dy_br = 4:
    # sqrt(2^2/22 + 1^2/10 + 4^2/22 + 1^2/10) = sqrt(20/22 + 0.2)
    assert d_change(prior, gt)[0, 0] == pytest.approx(math.sqrt(20 / 22 + 0.2))
    assert d_change(gt, gt)[0, 0] == 0.0
    # Normalised by the ground truth only, so it is not symmetric.
    assert d_change(gt, prior)[0, 0] == pytest.approx(
        math.sqrt(4 / 20 + 1 / 10 + 16 / 20 + 1 / 10)
    )


def test_d_change_is_pairwise():
    a = np.array([[0, 0, 4, 8], [10, 10, 14, 18], [0, 0, 2, 2]], float)
    g = np.array([[0, 0, 4, 8], [10, 10, 14, 18]], float)
    d = d_change(a, g)
    assert d.shape == (3, 2)
    assert d[0, 0] == 0.0 and d[1, 1] == 0.0
    # (0,0,2,2) vs (0,0,4,8): br differs by (2, 6): sqrt(36/8 + 4/4)
    assert d[2, 0] == pytest.approx(math.sqrt(36 / 8 + 4 / 4))


def test_kmeans_centroid_is_harmonic_mean():
    sizes = np.array([[10.0, 20.0], [40.0, 80.0]])
    prior = kmeans_priors(sizes, 1, np.random.default_rng(0))
    np.testing.assert_allclose(prior, [[16.0, 32.0]], rtol=1e-5)  # 2 / (1/10 + 1/40) = 16


def test_kmeans_recovers_toy_clusters():
    rng = np.random.default_rng(1)
    centres = np.array([[8.0, 20.0], [30.0, 70.0], [90.0, 160.0]])
    sizes = np.concatenate([c * (1 + 0.05 * rng.standard_normal((50, 2))) for c in centres])
    priors = kmeans_priors(sizes, 3, np.random.default_rng(2))
    assert priors.shape == (3, 2)
    np.testing.assert_allclose(priors, centres, rtol=0.05)
    with pytest.raises(UserError):
        kmeans_priors(sizes[:2], 3, np.random.default_rng(0))


def test_priors_file_round_trip(tmp_path):
    priors = np.array([[10.0, 20.0], [30.5, 60.25]], np.float32)
    save_priors(tmp_path / "p.json", priors, {"data": "toy"})
    np.testing.assert_allclose(load_priors(tmp_path / "p.json"), priors)
    (tmp_path / "bad.json").write_text('{"priors": [[1, -2]]}')
    with pytest.raises(UserError, match="positive"):
        load_priors(tmp_path / "bad.json")
    with pytest.raises(UserError, match="no such"):
        load_priors(tmp_path / "missing.json")


def test_match_priors_by_d_change():
    anchors = np.array(
        [[0, 0, 10, 20], [0, 0, 11, 21], [50, 50, 60, 70], [100, 100, 104, 108]], float
    )
    gt = np.array([[0, 0, 10, 20], [100, 100, 140, 180]], float)
    matched, dist = match_priors(anchors, gt, np.array([False, False]), 1.0, 2.0, 1)
    # Anchors 0 and 1 are within d_change 1 of box 0: sqrt(1/20+1/10) = 0.39 for anchor 1.
    assert matched[0] == 0 and matched[1] == 0
    assert matched[2] == -1  # far from both: negative
    # Box 1 fits no anchor well but still gets its closest one (anchor 3).
    assert matched[3] == 1
    assert dist[0] == 0.0
    # An ignored box makes its anchors "ignored" (-2), neither positive nor negative.
    matched, _ = match_priors(anchors, gt, np.array([True, False]), 1.0, 2.0, 1)
    assert matched[0] == -2 and matched[1] == -2
    # No ground truth: everything is negative.
    matched, dist = match_priors(anchors, np.zeros((0, 4)), np.zeros(0, bool), 1.0, 2.0)
    assert (matched == -1).all() and np.isinf(dist).all()


def test_receptive_field_rule():
    # RF_out = (RF_in - 1) * s + k from the output back: conv3 s1 -> 3, then conv3 s2 -> 7.
    assert receptive_field([(3, 2), (3, 1)]) == 7
    assert receptive_field([(3, 1), (3, 2)]) == 5
    assert receptive_field([(7, 2), (3, 2), (3, 1)]) == (((1 - 1) * 1 + 3 - 1) * 2 + 3 - 1) * 2 + 7
    # Priors go to the level whose RF is nearest twice their larger side (log scale).
    levels = assign_priors_to_levels(np.array([[10, 20], [60, 120], [10, 400]]), [40, 240, 800])
    assert levels.tolist() == [0, 1, 2]


def test_network_levels_and_anchor_order():
    priors = np.array([[4, 10], [10, 30], [30, 90], [60, 180]] * 5 + [[100, 200]], np.float32)
    net = Box2PixNet(NetworkConfig(width_multiplier=0.25, num_priors=21), priors)
    rf = net.level_rf
    assert rf[8] < rf[16] < rf[32] < rf[64]
    anchors = anchor_boxes(priors, net.prior_level.numpy(), 128, 96)
    import torch

    with torch.no_grad():
        sem, off, boxes, logits = net.eval()(torch.zeros(1, 3, 96, 128))
    assert sem.shape == (1, 2, 96, 128) and off.shape == (1, 2, 96, 128)
    assert boxes.shape == (1, len(anchors), 4) and logits.shape == (1, len(anchors))
    # The encoding inverts exactly.
    gt = anchors + np.array([1.0, -2.0, 3.0, 4.0], np.float32)
    np.testing.assert_allclose(decode_boxes(encode_boxes(gt, anchors), anchors), gt, atol=1e-4)
