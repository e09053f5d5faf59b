"""Semantic gate: a correct trajectory's re-render matches its video; wrong ones do not."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.gates import calibration as cal
from pipeline.gates.embedders import ClipEmbedder, SilhouetteEmbedder
from pipeline.gates.semantic import semantic_gate, worst_window
from tests.pipeline.gates import clips


def test_the_true_trajectory_passes_and_records_its_scores(go2, good_clip):
    clip, truth, _ = good_clip
    decision = semantic_gate(go2, clip.frames, truth, clip.meta.camera_model(), SilhouetteEmbedder())
    assert decision.passed, decision.reason
    assert decision.scores["similarity"] > 0.95 and decision.scores["threshold"] == SilhouetteEmbedder.default_threshold
    assert decision.scores["frames_compared"] == len(range(0, len(truth), 4))


def test_a_trajectory_with_extraction_sized_errors_passes(go2, good_clip):
    clip, truth, _ = good_clip
    noisy = cal.extraction_like(truth, np.random.default_rng(0), joint_deg=3.0, root_m=0.01)
    assert semantic_gate(go2, clip.frames, noisy, clip.meta.camera_model(), SilhouetteEmbedder()).passed


@pytest.mark.parametrize("wrong", ["other_motion", "time_shifted", "frozen"])
def test_wrong_trajectories_fail(go2, good_clip, other_clip, wrong):
    clip, truth, _ = good_clip
    states = cal.negatives(truth, other_clip[1], clip.meta.fps)[wrong]
    decision = semantic_gate(go2, clip.frames, states, clip.meta.camera_model(), SilhouetteEmbedder())
    assert not decision.passed and "re-render does not match the video" in decision.reason, decision.scores


def test_swapped_legs_fail_while_the_paw_waves(go2, other_clip):
    """Averaged over a whole clip a short gesture on the wrong leg weighs little (see bench/README.md);
    over the gesture itself it is caught."""
    import torch

    from pipeline.robot.kinematics import ForwardKinematics

    clip, truth, _ = other_clip  # sits, then waves the left front paw
    feet = ForwardKinematics(go2, dtype=torch.float64).feet(torch.as_tensor(truth.copy())).numpy()
    waving = np.nonzero(feet[:, 0, 2] > feet[0, 0, 2] + 0.05)[0]
    assert len(waving) > 12
    window = slice(waving[0], waving[-1] + 1)
    camera = clip.meta.camera_model()
    embedder = SilhouetteEmbedder()
    assert semantic_gate(go2, clip.frames[window], truth[window], camera, embedder).passed
    swapped = cal.swapped_legs(truth)[window]
    assert not semantic_gate(go2, clip.frames[window], swapped, camera, embedder).passed


def test_the_worst_window_is_the_lowest_mean_of_consecutive_compared_frames():
    similarity = np.array([0.99, 0.98, 0.6, 0.7, 0.99, 0.97])
    assert worst_window(similarity, 2) == pytest.approx(0.65)
    assert worst_window(similarity, 1) == pytest.approx(0.6)
    assert worst_window(similarity, 10) == pytest.approx(similarity.mean())  # shorter than a window: the clip


def test_a_warped_video_does_not_match_its_trajectory(go2, good_clip):
    clip, truth, _ = good_clip
    frames = clips.warped(clip.frames, clip.background, len(clip.frames) // 2)
    assert not semantic_gate(go2, frames, truth, clip.meta.camera_model(), SilhouetteEmbedder()).passed


def test_unusable_trajectories_are_rejected_with_a_reason(go2, good_clip):
    clip, truth, _ = good_clip
    camera = clip.meta.camera_model()
    short = semantic_gate(go2, clip.frames, truth[:-5], camera, SilhouetteEmbedder())
    assert not short.passed and "frames" in short.reason
    broken = truth.copy()
    broken[7, 9] = np.nan
    assert "not finite" in semantic_gate(go2, clip.frames, broken, camera, SilhouetteEmbedder()).reason


def test_calibration_puts_the_threshold_between_the_classes():
    result = cal.calibrate(np.array([0.97, 0.98, 0.99]), np.array([0.6, 0.8, 0.9]))
    assert 0.9 < result.threshold < 0.97 and result.auc == 1.0
    assert result.true_pass_rate == 1.0 and result.false_pass_rate == 0.0
    assert cal.roc_auc(np.array([0.5]), np.array([0.5])) == 0.5


def test_a_clip_image_encoder_from_a_tiny_config(good_clip, tmp_path):
    from transformers import CLIPVisionConfig, CLIPVisionModelWithProjection

    config = CLIPVisionConfig(
        hidden_size=32, intermediate_size=37, num_hidden_layers=2, num_attention_heads=4, image_size=32,
        patch_size=8, projection_dim=16,
    )  # fmt: skip
    CLIPVisionModelWithProjection(config).save_pretrained(tmp_path / "clip")
    embedder = ClipEmbedder(tmp_path / "clip")
    clip, _, _ = good_clip
    vectors = embedder.embed(clip.frames[:5])
    assert vectors.shape == (5, 16) and np.allclose(np.linalg.norm(vectors, axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(embedder.embed(clip.frames[:5]), vectors, atol=1e-6)  # deterministic
    with pytest.raises(FileNotFoundError, match="nothing is downloaded"):
        ClipEmbedder(tmp_path / "missing")
