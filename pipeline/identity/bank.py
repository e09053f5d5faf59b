"""The appearance bank: a few frames whose features cover how the robot looks across the fine-tuning set.

Greedy set cover over a pool of unit features: repeatedly add the frame that covers the most frames not
yet covered (cosine ≥ τ), until every frame is covered; the bank is the first N of that order.
Vectorised: coverage is computed in blocks of matrix products and gains are updated incrementally, so
the paper's pool of 148,040 features takes O(P²·D) work in all — minutes on one GPU.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class BankReport:
    size: int
    coverage: float  # share of the pool within τ of some bank entry
    mean_similarity: float  # mean over the pool of the best bank similarity


def _covered_counts(features: torch.Tensor, rows: torch.Tensor, tau: float, block: int) -> torch.Tensor:
    """(P,) for every frame, how many of ``rows`` (indices) lie within τ of it."""
    counts = torch.zeros(len(features), device=features.device)
    for start in range(0, len(rows), block):
        counts += (features[rows[start : start + block]] @ features.T >= tau).sum(0)
    return counts


def greedy_cover_order(
    features: torch.Tensor, tau: float = 0.8, limit: int | None = None, block: int = 2048
) -> list[int]:
    """Indices into ``features`` (P, D) in greedy set-cover order, until every frame is covered
    (or ``limit`` frames are chosen).

    Coverage is symmetric, so a frame's gain (how many uncovered frames it covers) drops, when frames
    S become covered, by how many of S it covers: each step costs O(|S|·P), all steps O(P²) together,
    and no P × P matrix is ever stored.
    """
    features = torch.nn.functional.normalize(features.float(), dim=-1)
    everyone = torch.arange(len(features), device=features.device)
    gains = _covered_counts(features, everyone, tau, block)
    uncovered = torch.ones(len(features), dtype=torch.bool, device=features.device)
    order: list[int] = []
    while bool(uncovered.any()) and (limit is None or len(order) < limit):
        best = int(torch.argmax(gains))
        order.append(best)
        newly = torch.nonzero(uncovered & (features @ features[best] >= tau)).squeeze(1)
        uncovered[newly] = False
        gains -= _covered_counts(features, newly, tau, block)
        gains[best] = -1  # chosen (its own gain is now 0 anyway; keep it out of ties)
    return order


def build_bank(features: torch.Tensor, size: int = 20, tau: float = 0.8) -> tuple[torch.Tensor, list[int]]:
    """The bank (N, D) and the pool indices it came from."""
    order = greedy_cover_order(features, tau, limit=size)
    bank = torch.nn.functional.normalize(features[order].float(), dim=-1)
    return bank, order


def report(features: torch.Tensor, bank: torch.Tensor, tau: float = 0.8, block: int = 4096) -> BankReport:
    features = torch.nn.functional.normalize(features.float(), dim=-1)
    best = torch.cat([(features[i : i + block] @ bank.T).max(dim=1).values for i in range(0, len(features), block)])
    return BankReport(len(bank), float((best >= tau).float().mean()), float(best.mean()))
