"""The hybrid loss of the SeekNet paper ("Loss Formulation").

- ``semantic_loss``: cross-entropy, normalised by the number of valid pixels,
- ``offset_loss``: L2 on the centre offset vectors, normalised by the number of valid pixels
  (person pixels of samples that have masks),
- ``box_loss``: L2 on the box corners (x_min, y_min, x_max, y_max) of positive priors,
- ``focal_loss``: focal loss (Lin et al. 2017) for person / background of each prior,
- ``UncertaintyWeighting``: the task-uncertainty weighting of Kendall et al. 2018 exactly as the
  paper's equation, L_total = sum_i L_i / sigma_i^2 + log sigma_i, with s_i = log sigma_i learnt.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

IGNORE_LABEL = 255
TASKS = ("sem", "off", "bbox", "cls")


def semantic_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Cross-entropy over valid pixels divided by their number.

    Args:
        logits: ``(B, C, H, W)`` class logits.
        labels: ``(B, H, W)`` int64 class per pixel, ``IGNORE_LABEL`` where not valid.
    """
    valid = labels != IGNORE_LABEL
    total = F.cross_entropy(logits, labels, ignore_index=IGNORE_LABEL, reduction="sum")
    return total / valid.sum().clamp(min=1)


def offset_loss(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Squared error of the offset vectors summed over valid pixels, divided by their number.

    Args:
        pred: ``(B, 2, H, W)`` predicted offsets.
        target: ``(B, 2, H, W)`` target offsets.
        valid: ``(B, H, W)`` bool, the pixels that have a target.
    """
    sq = ((pred - target) ** 2).sum(dim=1)
    return (sq * valid).sum() / valid.sum().clamp(min=1)


def box_loss(pred: torch.Tensor, target: torch.Tensor, positive: torch.Tensor) -> torch.Tensor:
    """Squared error of the four corner deltas of positive priors, averaged over positives.

    Args:
        pred: ``(B, A, 4)`` predicted corner deltas.
        target: ``(B, A, 4)`` target corner deltas (any value where not positive).
        positive: ``(B, A)`` bool.
    """
    sq = ((pred - target) ** 2).sum(dim=-1)
    return (sq * positive).sum() / positive.sum().clamp(min=1)


def focal_loss(
    logits: torch.Tensor,
    target: torch.Tensor,
    valid: torch.Tensor,
    alpha: float = 0.25,
    gamma: float = 2.0,
) -> torch.Tensor:
    """Binary focal loss summed over valid priors and divided by the number of positives.

    FL(p_t) = -alpha_t (1 - p_t)^gamma log(p_t); alpha = 0.25 and gamma = 2 and the
    normalisation by the number of positive anchors are Lin et al. 2017's defaults (section 3.3,
    5.1).

    Args:
        logits: ``(B, A)`` person logits.
        target: ``(B, A)`` float, 1 for positive priors, 0 for negative.
        valid: ``(B, A)`` bool, False for ignored priors.
    """
    ce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    p = torch.sigmoid(logits)
    p_t = p * target + (1 - p) * (1 - target)
    alpha_t = alpha * target + (1 - alpha) * (1 - target)
    loss = alpha_t * (1 - p_t) ** gamma * ce
    positives = (target * valid).sum().clamp(min=1)
    return (loss * valid).sum() / positives


class UncertaintyWeighting(nn.Module):
    """Learned task uncertainties: ``sum_i exp(-2 s_i) L_i + s_i`` with ``s_i = log sigma_i``.

    This is the paper's equation (1/sigma^2 * L + log sigma per task), parametrised by
    s = log sigma for numerical stability as Kendall et al. 2018 recommend (section 3.2).
    """

    def __init__(self, tasks: tuple[str, ...] = TASKS) -> None:
        super().__init__()
        self.tasks = tasks
        self.log_sigma = nn.Parameter(torch.zeros(len(tasks)))

    def forward(self, losses: dict[str, torch.Tensor]) -> torch.Tensor:
        total = self.log_sigma.new_zeros(())
        for i, task in enumerate(self.tasks):
            s = self.log_sigma[i]
            total = total + torch.exp(-2.0 * s) * losses[task] + s
        return total
