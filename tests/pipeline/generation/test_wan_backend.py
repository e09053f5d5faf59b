"""The Wan2.2 backend on a tiny random config: same interface and artifacts as ``sim``, LoRA on the low-noise expert."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.generation.video_io import VideoMeta, read_clip, read_video
from pipeline.generation.wan import WanGenerator, WanSettings
from pipeline.prompts.proposal import parse_prompt

TINY = dict(width=32, height=16, num_frames=9, fps=16.0, steps=2, max_sequence_length=16, dtype="float32", device="cpu")


def _film(go2, weights, out, lora=None, seed=3, **kw):
    generator = WanGenerator(go2, WanSettings(**{**TINY, **kw}), weights, lora)
    return generator.generate(parse_prompt("sit down"), None, go2.canonical_camera, seed, out)


def test_a_clip_comes_out_with_the_shape_fps_and_metadata_of_the_interface(go2, tiny_wan22, tmp_path):
    made = _film(go2, tiny_wan22, tmp_path / "clip")
    meta = VideoMeta.read(made.meta_path)
    assert (meta.fps, meta.width, meta.height, meta.num_frames) == (16.0, 32, 16, 9)
    assert meta.generator == "wan22" and meta.seed == 3 and "sits down" in meta.prompt["generation_prompt"]
    camera = meta.camera_model()
    assert (camera.width, camera.height) == (32, 16) and camera.fovy == go2.canonical_camera.fovy  # same view
    assert read_clip(made.video, meta).shape == (9, 16, 32, 3)
    assert (made.video.parent / "reference.png").is_file() and made.truth is None


def test_the_trained_lora_changes_what_the_low_noise_expert_draws(
    go2, tiny_wan22, tiny_dinov2, tiny_finetune_set, tmp_path
):
    from pipeline.identity.encoders import Dinov2Encoder
    from pipeline.identity.finetune import FinetuneConfig, Finetuner
    from pipeline.identity.wan_lora import StepSettings

    cfg = FinetuneConfig(steps=5, learning_rate=5e-2, rank=4, num_frames=9, height=16, width=16, margin=0.5,
                         max_sequence_length=16, dtype="float32", gradient_checkpointing=False,
                         step=StepSettings(ic_frames=4))  # fmt: skip
    Finetuner(cfg, tiny_finetune_set, tiny_wan22, Dinov2Encoder(tiny_dinov2), tmp_path / "lora").run(log=lambda _: None)
    # Six steps, so that the low-noise expert (σ < 0.9) takes a real share of the sampling.
    base = read_video(_film(go2, tiny_wan22, tmp_path / "base", steps=6).video)[0]
    tuned = read_video(_film(go2, tiny_wan22, tmp_path / "tuned", lora=str(tmp_path / "lora"), steps=6).video)[0]
    again = read_video(_film(go2, tiny_wan22, tmp_path / "again", steps=6).video)[0]
    assert np.array_equal(base, again)  # same seed, same clip
    assert not np.array_equal(base, tuned)


def test_missing_weights_and_bad_sizes_are_refused(go2, tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing is downloaded"):
        _film(go2, tmp_path / "nowhere", tmp_path / "out")
    with pytest.raises(ValueError, match="4k \\+ 1"):
        WanSettings(num_frames=80)
    with pytest.raises(ValueError, match="multiples of 16"):
        WanSettings(width=830)


def test_the_defaults_are_the_papers_clip():
    s = WanSettings()
    assert (s.width, s.height, s.fps) == (832, 480, 24.0) and s.num_frames / s.fps >= 10.0
