"""The Identity Consistency loss: every generated frame should look like some frame of the bank.

L_IC = mean over T frames of max(0, m_id − max_j cos(f_t, bank_j)). The margin m_id comes from a
calibration pass over baseline generations (``calibrate_margin``).
"""

from __future__ import annotations

import torch


def nearest_bank_similarity(features: torch.Tensor, bank: torch.Tensor) -> torch.Tensor:
    """(T,) the best cosine similarity of each frame feature to the bank (both unit rows)."""
    return (features @ bank.T).max(dim=-1).values


def identity_consistency_loss(features: torch.Tensor, bank: torch.Tensor, margin: float) -> torch.Tensor:
    return torch.relu(margin - nearest_bank_similarity(features, bank)).mean()


def calibrate_margin(baseline_similarities: torch.Tensor, quantile: float = 0.5) -> float:
    """The margin from baseline generations' nearest-bank similarities: frames below this quantile of
    the baseline are pushed up, those above it cost nothing."""
    return float(torch.quantile(baseline_similarities.float().flatten(), quantile))
