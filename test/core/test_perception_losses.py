"""Each loss term of the hybrid loss and the Kendall uncertainty weighting."""

import math

import pytest
import torch
from torch.nn import functional as F

from seeknet_core.perception.losses import (
    IGNORE_LABEL,
    UncertaintyWeighting,
    box_loss,
    focal_loss,
    offset_loss,
    semantic_loss,
)


def test_semantic_loss_is_normalised_by_valid_pixels():
    logits = torch.tensor([[[[2.0, 0.0, 1.0]], [[0.0, 1.0, 3.0]]]])  # (1, 2, 1, 3)
    labels = torch.tensor([[[0, 1, IGNORE_LABEL]]])
    expected = (
        -F.log_softmax(logits[0, :, 0, 0], 0)[0] - F.log_softmax(logits[0, :, 0, 1], 0)[1]
    ) / 2  # two valid pixels; the ignored one adds nothing
    assert semantic_loss(logits, labels).item() == pytest.approx(expected.item(), rel=1e-6)
    # All pixels ignored: zero, not NaN.
    assert semantic_loss(logits, torch.full((1, 1, 3), IGNORE_LABEL)).item() == 0.0


def test_offset_loss_l2_over_valid_pixels():
    pred = torch.zeros(1, 2, 1, 3)
    target = torch.tensor([[[[1.0, 2.0, 5.0]], [[0.0, 2.0, 5.0]]]])
    valid = torch.tensor([[[True, True, False]]])
    # (1^2 + 0^2) + (2^2 + 2^2) over 2 valid pixels
    assert offset_loss(pred, target, valid).item() == pytest.approx(9.0 / 2)
    assert offset_loss(pred, target, torch.zeros_like(valid)).item() == 0.0


def test_box_loss_l2_on_corners_of_positives():
    pred = torch.zeros(1, 3, 4)
    target = torch.tensor([[[1.0, 1.0, 1.0, 1.0], [0.5, 0, 0, 0], [9.0, 9, 9, 9]]])
    positive = torch.tensor([[True, True, False]])
    assert box_loss(pred, target, positive).item() == pytest.approx((4.0 + 0.25) / 2)


def test_focal_loss_matches_formula_and_down_weights_easy_examples():
    logits = torch.tensor([[2.0, -1.0, 0.5]])
    target = torch.tensor([[1.0, 0.0, 0.0]])
    valid = torch.tensor([[True, True, False]])
    p = torch.sigmoid(logits)[0]
    expected = (
        -0.25 * (1 - p[0]) ** 2 * torch.log(p[0]) - 0.75 * p[1] ** 2 * torch.log(1 - p[1])
    ) / 1  # one positive
    assert focal_loss(logits, target, valid).item() == pytest.approx(expected.item(), rel=1e-5)
    # gamma = 0 and alpha = 0.5 reduce to half the binary cross-entropy per positive.
    bce = F.binary_cross_entropy_with_logits(logits[:, :2], target[:, :2], reduction="sum")
    assert focal_loss(logits, target, valid, alpha=0.5, gamma=0.0).item() == pytest.approx(
        0.5 * bce.item(), rel=1e-5
    )
    # An easy negative contributes far less than under plain cross-entropy.
    easy = focal_loss(torch.tensor([[-4.0]]), torch.zeros(1, 1), torch.ones(1, 1, dtype=bool))
    assert easy.item() < 0.01 * F.softplus(torch.tensor(-4.0)).item()


def test_kendall_weighting_is_the_papers_equation():
    weighting = UncertaintyWeighting()
    losses = {"sem": torch.tensor(1.0), "off": torch.tensor(2.0), "bbox": torch.tensor(3.0),
              "cls": torch.tensor(4.0)}  # fmt: skip
    assert weighting(losses).item() == pytest.approx(10.0)  # sigma = 1: plain sum
    with torch.no_grad():
        weighting.log_sigma.copy_(torch.tensor([0.0, math.log(2.0), 0.0, -1.0]))
    sigma = torch.tensor([1.0, 2.0, 1.0, math.exp(-1.0)])
    values = torch.tensor([1.0, 2.0, 3.0, 4.0])
    expected = (values / sigma**2 + torch.log(sigma)).sum()
    assert weighting(losses).item() == pytest.approx(expected.item(), rel=1e-6)


def test_kendall_weighting_learns_the_optimal_sigma():
    # d/ds [exp(-2 s) L + s] = 0  ->  s* = 0.5 * log(2 L)
    weighting = UncertaintyWeighting(tasks=("a", "b"))
    opt = torch.optim.Adam(weighting.parameters(), lr=0.05)
    losses = {"a": torch.tensor(0.1), "b": torch.tensor(5.0)}
    for _ in range(800):
        opt.zero_grad()
        weighting(losses).backward()
        opt.step()
    s = weighting.log_sigma.detach()
    assert s[0].item() == pytest.approx(0.5 * math.log(0.2), abs=0.02)
    assert s[1].item() == pytest.approx(0.5 * math.log(10.0), abs=0.02)
