"""FID, FVD and the identity score, with randomly initialised feature networks (real numbers need real weights)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.generation.video_io import write_mp4
from pipeline.identity.feature_networks import InceptionV3Features, R3D18Features, load_network
from pipeline.identity.video_metrics import evaluate_videos, frechet_distance, identity_scores


def test_the_frechet_distance_matches_the_closed_form_for_gaussians():
    rng = np.random.default_rng(0)
    a = rng.normal(0.0, 1.0, size=(20_000, 3))
    b = rng.normal(0.5, 2.0, size=(20_000, 3))
    # Diagonal Gaussians: |Δμ|² + Σ (σa − σb)² = 3·0.25 + 3·(1 − 2)²
    assert frechet_distance(a, b) == pytest.approx(3 * 0.25 + 3 * 1.0, rel=0.03)
    assert frechet_distance(a, a) == pytest.approx(0.0, abs=1e-6)
    few = rng.normal(size=(10, 64))  # fewer vectors than dimensions: singular covariances, as with few clips
    assert frechet_distance(few, few) == pytest.approx(0.0, abs=1e-4)
    assert frechet_distance(few, few + 1.0) == pytest.approx(64.0, rel=1e-6)  # a shift moves only the means
    with pytest.raises(ValueError, match="at least 2"):
        frechet_distance(a[:1], b)


def test_the_networks_give_pool_features_and_load_torchvision_style_checkpoints(tmp_path):
    torch.manual_seed(0)
    inception, r3d = InceptionV3Features().eval(), R3D18Features().eval()
    with torch.no_grad():
        assert inception(torch.rand(2, 3, 64, 80)).shape == (2, 2048)
        assert r3d(torch.rand(2, 3, 8, 40, 60)).shape == (2, 512)
    path = tmp_path / "inception.pth"
    state = inception.state_dict() | {"AuxLogits.fc.weight": torch.zeros(1)}  # torchvision's aux head is ignored
    torch.save(state, path)
    loaded = load_network(InceptionV3Features, path, "InceptionV3")
    x = torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        assert torch.allclose(loaded(x), inception(x))
    with pytest.raises(FileNotFoundError, match="nothing is downloaded"):
        load_network(R3D18Features, tmp_path / "r3d.pth", "R3D-18")


def _clips(folder, colour, count=3, frames=16):
    for i in range(count):
        video = np.zeros((frames, 32, 32, 3), np.uint8)
        video[:] = colour
        for t in range(frames):
            video[t, 8:24, (t + i) % 16 : (t + i) % 16 + 12] = (220, 140, 40)
        write_mp4(video, folder / f"clip{i}.mp4", 16.0)
    return folder


def test_fid_and_fvd_are_near_zero_for_the_same_clips_and_grow_for_different_ones(tmp_path):
    torch.manual_seed(0)
    # Any extractor can be passed in: small ones here (the real networks' shapes are the test above's).
    small = torch.nn.Sequential(torch.nn.Flatten(), torch.nn.Linear(3 * 32 * 32, 8))
    small_3d = torch.nn.Sequential(torch.nn.Flatten(), torch.nn.Linear(3 * 4 * 32 * 32, 8))
    ref = _clips(tmp_path / "ref", (40, 60, 80))
    same = _clips(tmp_path / "same", (40, 60, 80))
    other = _clips(tmp_path / "other", (200, 200, 200))
    with torch.no_grad():
        close = evaluate_videos(same, ref, inception=small, r3d=small_3d, clip_frames=4)
        far = evaluate_videos(other, ref, inception=small, r3d=small_3d, clip_frames=4)
    assert close.fid == pytest.approx(0.0, abs=1e-3) and close.fvd == pytest.approx(0.0, abs=1e-3)
    assert far.fid > 0.1 and far.fvd > 0.1
    assert (close.generated, close.reference) == (3, 3)


def test_the_identity_score_is_each_clips_mean_nearest_bank_similarity(tmp_path, tiny_dinov2):
    from pipeline.identity.encoders import Dinov2Encoder

    encoder = Dinov2Encoder(tiny_dinov2)
    clips = sorted(_clips(tmp_path / "gen", (40, 60, 80), count=2).glob("*.mp4"))
    with torch.no_grad():
        from pipeline.generation.video_io import read_video

        first = torch.from_numpy(read_video(clips[0])[0][:1]).permute(0, 3, 1, 2).float() / 255
        bank = encoder(first)
    scores = identity_scores(clips, encoder, bank, stride=4)
    assert set(scores) == {"clip0.mp4", "clip1.mp4"}
    assert all(0.0 < s <= 1.0 + 1e-6 for s in scores.values())
    assert scores["clip0.mp4"] > 0.9  # its own first frame is the bank
