"""Tiny randomly initialised stand-ins for the real pretrained models, saved as local weight folders.

Shapes follow diffusers' own Wan2.2 I2V fast tests (two experts, a 3-channel-base VAE, a tiny T5); the
tokenizer is a word-level one built here, since no tokenizer can be downloaded.
"""

from __future__ import annotations

from pathlib import Path

import torch

TEXT = (
    "a robot dog quadruped unitree go2 stands sits walks trots turns bows waves dances nods its head left right "
    "paw leg slowly quickly gently then and the in on of to up down around place camera fixed view"
)


def tiny_tokenizer():
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import PreTrainedTokenizerFast

    vocab = {w: i for i, w in enumerate(["<pad>", "</s>", "<unk>", *TEXT.split()])}
    tok = Tokenizer(models.WordLevel(vocab=vocab, unk_token="<unk>"))
    tok.pre_tokenizer = pre_tokenizers.Whitespace()
    return PreTrainedTokenizerFast(tokenizer_object=tok, pad_token="<pad>", eos_token="</s>", unk_token="<unk>")


def tiny_expert():
    from diffusers import WanTransformer3DModel

    return WanTransformer3DModel(
        patch_size=(1, 2, 2), num_attention_heads=2, attention_head_dim=12, in_channels=36, out_channels=16,
        text_dim=32, freq_dim=256, ffn_dim=32, num_layers=2, cross_attn_norm=True,
        qk_norm="rms_norm_across_heads", rope_max_seq_len=32,
    )  # fmt: skip


def save_tiny_wan22(path: Path) -> Path:
    """A Wan2.2-I2V-A14B-shaped diffusers folder (both experts, boundary 0.9) with random weights."""
    from diffusers import AutoencoderKLWan, FlowMatchEulerDiscreteScheduler, WanImageToVideoPipeline
    from transformers import UMT5Config, UMT5EncoderModel

    torch.manual_seed(0)
    vae = AutoencoderKLWan(base_dim=3, z_dim=16, dim_mult=[1, 1, 1, 1], num_res_blocks=1,
                           temperal_downsample=[False, True, True])  # fmt: skip
    tokenizer = tiny_tokenizer()
    text_encoder = UMT5EncoderModel(UMT5Config(vocab_size=len(tokenizer), d_model=32, d_kv=8, d_ff=37, num_layers=2,
                                           num_heads=4, decoder_start_token_id=0))  # fmt: skip
    pipe = WanImageToVideoPipeline(
        tokenizer=tokenizer,
        text_encoder=text_encoder,
        vae=vae,
        scheduler=FlowMatchEulerDiscreteScheduler(shift=5.0),
        transformer=tiny_expert(),
        transformer_2=tiny_expert(),
        boundary_ratio=0.9,
    )
    pipe.save_pretrained(path)
    return path


def save_tiny_dinov2(path: Path, image_size: int = 28) -> Path:
    from transformers import Dinov2Config, Dinov2Model

    torch.manual_seed(0)
    config = Dinov2Config(hidden_size=32, num_hidden_layers=2, num_attention_heads=4, intermediate_size=37,
                          image_size=image_size, patch_size=14)  # fmt: skip
    Dinov2Model(config).save_pretrained(path)
    return path


def write_tiny_finetune_set(root: Path, clips: int = 3, frames: int = 8, size: int = 32) -> Path:
    """``metadata.csv`` + short clips of an orange block (the "robot") moving over a plain floor."""
    import csv

    import numpy as np

    from pipeline.generation.video_io import write_mp4

    prompts = ["a robot dog sits", "a robot dog walks", "a robot dog bows", "a robot dog waves"]
    rows = []
    for i in range(clips):
        video = np.zeros((frames, size, size, 3), np.uint8)
        video[:] = (40, 60, 80)
        for t in range(frames):
            x = 4 + t // 2 + i
            video[t, 10:22, x : x + 10] = (200, 120 + 30 * i, 40)
        write_mp4(video, root / "videos" / f"{i:05d}.mp4", 24.0)
        rows.append({"video": f"videos/{i:05d}.mp4", "prompt": prompts[i % len(prompts)]})
    with (root / "metadata.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["video", "prompt"])
        writer.writeheader()
        writer.writerows(rows)
    return root
