"""The robot LoRA's training step on tiny random Wan2.2 / DINOv2 configs (shapes as diffusers' tests)."""

from __future__ import annotations

import pytest
import torch

from pipeline.generation.wan import load_wan_pipeline
from pipeline.identity.encoders import Dinov2Encoder
from pipeline.identity.finetune_data import ClipDataset, read_finetune_set
from pipeline.identity.wan_lora import LORA_TARGETS, LowNoiseStep, StepSettings, add_robot_lora


@pytest.fixture
def setup(tiny_wan22, tiny_dinov2, tiny_finetune_set):
    pipe = load_wan_pipeline(tiny_wan22, torch.float32, low_noise_only=True)
    assert pipe.transformer is None  # the high-noise expert is never loaded for training
    params = add_robot_lora(pipe.transformer_2, rank=4)
    torch.manual_seed(0)
    bank = torch.nn.functional.normalize(torch.randn(4, 32), dim=-1)
    step = LowNoiseStep(pipe, Dinov2Encoder(tiny_dinov2), bank, StepSettings(ic_frames=4))
    clips = read_finetune_set(tiny_finetune_set)
    data = ClipDataset(clips, num_frames=9, fps=16.0, height=16, width=16)
    video = torch.stack([data[i]["video"] for i in range(len(data))])
    with torch.no_grad():
        embeds = torch.cat([
            pipe.encode_prompt(c.prompt, do_classifier_free_guidance=False, max_sequence_length=16, device="cpu")[0]
            for c in clips
        ])  # fmt: skip
    return pipe, params, step, video, embeds


def test_the_lora_sits_on_the_attention_and_feed_forward_layers_only(setup):
    pipe, params, *_ = setup
    names = [n for n, p in pipe.transformer_2.named_parameters() if p.requires_grad]
    assert names and all("lora_" in n for n in names) and len(names) == len(params)
    wrapped = {n.rsplit(".lora_", 1)[0] for n in names}
    assert all(any(w.endswith(t) for t in LORA_TARGETS) for w in wrapped)
    assert any(w.endswith("attn1.to_q") for w in wrapped) and any(w.endswith("attn2.to_out.0") for w in wrapped)
    assert any(w.endswith("ffn.net.0.proj") for w in wrapped) and any(w.endswith("ffn.net.2") for w in wrapped)


def test_only_lora_parameters_receive_gradients_and_the_ic_term_reaches_them_through_the_decode(setup):
    pipe, params, step, video, embeds = setup
    losses = step.losses(
        pipe.transformer_2, video[:1], embeds[:1], margin=1.0, generator=torch.Generator().manual_seed(0)
    )
    assert torch.isfinite(losses.total) and losses.identity > 0
    losses.identity.backward()  # the IC term alone: its only path to the LoRA is x̂0 → VAE decode → DINOv2
    graded = {n for n, p in pipe.transformer_2.named_parameters() if p.grad is not None}
    assert graded and all("lora_" in n for n in graded)
    assert sum(float(p.grad.abs().sum()) for p in params if p.grad is not None) > 0
    assert all(p.grad is None for p in pipe.vae.parameters()) and all(p.grad is None for p in step.encoder.parameters())


def test_a_few_steps_lower_the_loss_on_a_tiny_set(setup):
    pipe, params, step, video, embeds = setup

    def held_out_loss() -> float:  # the same noise and σ every time
        with torch.no_grad():
            return float(step.losses(pipe.transformer_2, video, embeds, 0.9, torch.Generator().manual_seed(7)).total)

    before = held_out_loss()
    optimizer = torch.optim.AdamW(params, lr=5e-3)
    for i in range(40):
        losses = step.losses(pipe.transformer_2, video, embeds, 0.9, torch.Generator().manual_seed(100 + i))
        assert torch.isfinite(losses.total)
        losses.total.backward()
        optimizer.step()
        optimizer.zero_grad()
    after = held_out_loss()
    assert after < 0.9 * before  # 1.80 → 1.51 when written


def test_the_ic_term_can_decode_only_the_first_latent_frames(setup):
    pipe, _, step, video, _ = setup
    z0, condition = step.encode(video[:1])
    assert z0.shape == (1, 16, 3, 2, 2) and condition.shape == (1, 20, 3, 2, 2)  # 9 frames → 3 latents; mask + image
    assert step.decode(z0).shape[2] == 9
    short = LowNoiseStep(pipe, step.encoder, step.bank, StepSettings(ic_latent_frames=2))
    assert short.decode(z0).shape[2] == 5  # causal VAE: 2 latents → 4·(2 − 1) + 1 frames
