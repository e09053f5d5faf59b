"""Appearance bank by greedy set cover, the IC loss, and the DINOv2 encoder on a tiny config."""

from __future__ import annotations

import pytest
import torch

from pipeline.identity.bank import build_bank, greedy_cover_order, report
from pipeline.identity.loss import calibrate_margin, identity_consistency_loss, nearest_bank_similarity


def _clusters(n_per: int = 30, centres: int = 4, dim: int = 16, spread: float = 0.05, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    c = torch.nn.functional.normalize(torch.randn(centres, dim, generator=g), dim=-1)
    x = c.repeat_interleave(n_per, 0) + spread * torch.randn(centres * n_per, dim, generator=g)
    return torch.nn.functional.normalize(x, dim=-1)


def _brute_force_greedy(features: torch.Tensor, tau: float) -> list[int]:
    cover = features @ features.T >= tau
    uncovered = torch.ones(len(features), dtype=torch.bool)
    order = []
    while uncovered.any():
        best = int(torch.argmax((cover & uncovered).sum(1)))
        order.append(best)
        uncovered &= ~cover[best]
    return order


def test_greedy_cover_matches_the_brute_force_definition():
    for seed in range(3):
        features = _clusters(n_per=25, centres=6, spread=0.25, seed=seed)
        assert greedy_cover_order(features, 0.8, block=7) == _brute_force_greedy(features, 0.8)
        assert greedy_cover_order(features, 0.8, limit=3) == _brute_force_greedy(features, 0.8)[:3]


def test_the_bank_picks_one_frame_per_look_and_covers_the_pool():
    features = _clusters()
    bank, order = build_bank(features, size=20, tau=0.8)
    assert len(order) == 4 and sorted(i // 30 for i in order) == [0, 1, 2, 3]  # one per cluster, then covered
    r = report(features, bank, tau=0.8)
    assert r.coverage == 1.0 and r.mean_similarity > 0.9 and r.size == 4


def test_the_ic_loss_is_zero_above_the_margin_and_pulls_frames_towards_the_bank():
    bank = torch.eye(3)
    on_bank = torch.eye(3)[:2]
    assert identity_consistency_loss(on_bank, bank, margin=0.9) == 0
    off = torch.nn.functional.normalize(torch.tensor([[1.0, 1.0, 1.0]]), dim=-1).requires_grad_(True)
    loss = identity_consistency_loss(off, bank, margin=0.9)
    assert torch.isclose(loss, torch.tensor(0.9 - 3**-0.5))
    loss.backward()
    assert off.grad is not None and off.grad.abs().sum() > 0
    sims = nearest_bank_similarity(torch.eye(3), bank)
    assert torch.allclose(sims, torch.ones(3))
    assert calibrate_margin(torch.tensor([0.5, 0.6, 0.7, 0.8, 0.9])) == pytest.approx(0.7)


def test_a_tiny_dinov2_encoder_passes_gradients_to_its_input(tmp_path):
    from transformers import Dinov2Config, Dinov2Model

    from pipeline.identity.encoders import Dinov2Encoder

    config = Dinov2Config(hidden_size=32, num_hidden_layers=2, num_attention_heads=4, intermediate_size=37,
                          image_size=28, patch_size=14)  # fmt: skip
    torch.manual_seed(0)
    Dinov2Model(config).save_pretrained(tmp_path / "dino")
    encoder = Dinov2Encoder(tmp_path / "dino")
    images = torch.rand(3, 3, 40, 60, requires_grad=True)
    features = encoder(images)
    assert features.shape == (3, 32) and torch.allclose(features.norm(dim=-1), torch.ones(3), atol=1e-5)
    (features * torch.randn(3, 32)).sum().backward()
    assert images.grad is not None and images.grad.abs().sum() > 0
    assert all(not p.requires_grad for p in encoder.parameters())  # frozen
    with pytest.raises(FileNotFoundError, match="nothing is downloaded"):
        Dinov2Encoder(tmp_path / "missing")
