"""Loading a network's weights from a ``torch.save`` file, with errors a user can act on."""

from __future__ import annotations

from pathlib import Path

import torch

from seeknet_core.errors import UserError


def load_weights(module: torch.nn.Module, path: str | Path) -> None:
    """Load the state dict at ``path`` into ``module`` (``weights_only=True``: no code runs).

    Raises:
        UserError: the file is not a weights file, or its tensors do not fit ``module`` (the
            message gives the first mismatch, not torch's listing of every one).
    """
    path = Path(path)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a foreign or damaged file
        raise UserError(f"{path}: not a PyTorch weights file ({type(exc).__name__})") from exc
    if not isinstance(state, dict):
        raise UserError(f"{path}: holds a {type(state).__name__}, not a network's weights")
    try:
        module.load_state_dict(state)
    except (RuntimeError, KeyError, TypeError, ValueError) as exc:
        problems = [line.strip() for line in str(exc).strip().splitlines()[1:] if line.strip()]
        first = problems[0] if problems else str(exc).strip()
        more = f"; {len(problems) - 1} more" if len(problems) > 1 else ""
        raise UserError(
            f"{path}: the weights do not fit the network its card describes ({first}{more})"
        ) from exc
