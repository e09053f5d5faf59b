"""Kinematic fitting recovers known trajectories from their 2D landmarks under the clip's camera."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline import rotations as rot
from pipeline.extraction.fitting import ClipLandmarks, FitSettings, KinematicFitter
from pipeline.generation.choreography import Choreographer
from pipeline.motion.resample import resample
from pipeline.prompts.proposal import parse_prompt
from pipeline.robot.kinematics import ForwardKinematics


@pytest.fixture(scope="module")
def clip(go2):
    """A choreographed clip at video rate and its exact landmark pixels from the canonical camera."""
    truth = resample(Choreographer(go2)(parse_prompt("sit down, then wave your left paw"), seed=1).motion, 24.0)
    fk = ForwardKinematics(go2, dtype=torch.float64)
    pixels = go2.canonical_camera.project_np(fk.landmarks(torch.tensor(truth.states)).numpy())
    return truth, pixels


def _errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float, float]:
    mpjpe = float(np.degrees(np.abs(estimate[:, 7:] - truth[:, 7:]).mean()))
    root_cm = float(100 * np.linalg.norm(estimate[:, :3] - truth[:, :3], axis=1).mean())
    root_deg = float(np.degrees(rot.np_apply(rot.angle_between, estimate[:, 3:7], truth[:, 3:7]).mean()))
    return mpjpe, root_cm, root_deg


def test_noisy_landmarks_give_back_the_trajectory(go2, clip):
    truth, pixels = clip
    noisy = pixels + np.random.default_rng(0).normal(scale=1.0, size=pixels.shape)  # 1 px detector noise
    result = KinematicFitter(go2).fit(noisy, np.ones(pixels.shape[:2]), go2.canonical_camera, fps=24.0)
    mpjpe, root_cm, root_deg = _errors(result.frame_states, truth.states)
    assert mpjpe < 4.0 and root_cm < 2.0 and root_deg < 2.0, (mpjpe, root_cm, root_deg)
    assert result.mean_px < 2.5 and result.max_px < 6.0
    np.testing.assert_allclose(result.frame_states[0], go2.default_state())  # frame 0 anchored
    assert result.motion.fps == 50.0 and abs(result.motion.duration - truth.duration) < 0.03
    lo, hi = go2.joint_limits.T
    assert ((result.motion.joint_pos >= lo - 1e-9) & (result.motion.joint_pos <= hi + 1e-9)).all()
    assert result.contact.mean() > 0.5  # most of a sit-and-wave is planted feet


def test_unconfident_landmarks_are_ignored(go2, clip):
    truth, pixels = clip
    corrupted = pixels.copy()
    confidence = np.ones(pixels.shape[:2])
    rng = np.random.default_rng(1)
    bad = rng.random(confidence.shape) < 0.15
    corrupted[bad] += rng.normal(scale=80.0, size=(bad.sum(), 2))  # wild detections ...
    confidence[bad] = 0.05  # ... that the detector doubts
    result = KinematicFitter(go2).fit(corrupted, confidence, go2.canonical_camera, fps=24.0)
    mpjpe, root_cm, _ = _errors(result.frame_states, truth.states)
    assert mpjpe < 4.0 and root_cm < 2.0, (mpjpe, root_cm)


def test_frames_without_confident_landmarks_have_unknown_error(go2, clip):
    _, pixels = clip
    confidence = np.ones(pixels.shape[:2])
    confidence[5:8] = 0.0
    short = FitSettings(iterations=30, contact_iterations=15)  # what is unseen does not wait for convergence
    result = KinematicFitter(go2, short).fit(pixels, confidence, go2.canonical_camera, fps=24.0)
    assert np.isinf(result.reprojection_px[5:8]).all() and np.isfinite(result.reprojection_px[:5]).all()
    assert result.stats["unseen_frames"] == 3 and np.isinf(result.max_px)


def test_left_and_right_legs_the_detector_swapped_are_swapped_back(go2, clip):
    truth, pixels = clip
    names = go2.description.landmark_names
    pairs = [(names.index(f"FL_{p}"), names.index(f"FR_{p}")) for p in ("foot", "knee")]
    frames = np.flatnonzero(np.abs(truth.states[:, 8] - truth.states[:, 11]) > 0.3)  # the paw is up: legs apart
    swapped_frames = frames[len(frames) // 2 : len(frames) // 2 + 6]
    assert len(swapped_frames) == 6
    detected = pixels.copy()
    for a, b in pairs:
        detected[swapped_frames, a], detected[swapped_frames, b] = pixels[swapped_frames, b], pixels[swapped_frames, a]
    confidence = np.ones(pixels.shape[:2])
    fixed = KinematicFitter(go2).fit(detected, confidence, go2.canonical_camera, fps=24.0)
    as_detected = KinematicFitter(go2, FitSettings(swap_ratio=0.0)).fit(
        detected, confidence, go2.canonical_camera, fps=24.0
    )
    # At least half of the 12 swapped detections come back; the fit explains the rest either way.
    assert fixed.stats["swapped_pairs"] >= 6 and as_detected.stats["swapped_pairs"] == 0
    mpjpe_fixed, _, _ = _errors(fixed.frame_states, truth.states)
    mpjpe_detected, _, _ = _errors(as_detected.frame_states, truth.states)
    assert mpjpe_fixed < 3.0 and mpjpe_fixed < mpjpe_detected, (mpjpe_fixed, mpjpe_detected)
    assert fixed.max_px < as_detected.max_px / 2  # swapped back, the detections agree with the fit


def test_clips_packed_in_one_fit_each_get_their_own_fit(go2, clip):
    """Clips of different lengths and rates fitted together (the GPU's way) give what each gives alone: the
    shorter clip's padding changes nothing, and a clip that converges first stops where it would alone."""
    _, pixels = clip
    rng = np.random.default_rng(3)
    noisy = pixels + rng.normal(scale=1.0, size=pixels.shape)
    confidence = np.ones(pixels.shape[:2])
    short = noisy[:60] + rng.normal(scale=2.0, size=noisy[:60].shape)
    fitter = KinematicFitter(go2)
    clips = [ClipLandmarks(noisy, confidence, 24.0), ClipLandmarks(short, confidence[:60], 30.0)]
    packed = fitter.fit_many(clips, go2.canonical_camera)
    for clip_landmarks, together in zip(clips, packed, strict=True):
        alone = fitter.fit(clip_landmarks.keypoints, clip_landmarks.confidence, go2.canonical_camera,
                           clip_landmarks.fps)  # fmt: skip
        assert together.frame_states.shape == alone.frame_states.shape
        np.testing.assert_allclose(together.frame_states, alone.frame_states, atol=1e-6)
        np.testing.assert_allclose(together.reprojection_px, alone.reprojection_px, atol=1e-6)
        assert together.motion.fps == 50.0 and together.stats == pytest.approx(alone.stats, abs=1e-6)


def test_a_robot_pronking_away_from_the_camera_keeps_its_root(go2, tmp_path):
    """Small and far, its rigid landmarks a few pixels off, a pronk's PnP start jumped 2 m between frames, and the fit
    stayed there (root metres off, its residual under the geometric gate's limit). Starts faster than any robot runs are
    refused now (``FitSettings.max_root_speed``), and the root stays within centimetres of the truth."""
    from pipeline.extraction.extract import extract
    from pipeline.extraction.keypoints import KeypointDetector
    from pipeline.extraction.weights import DEFAULT_CHECKPOINT
    from pipeline.generation.backend import film
    from pipeline.generation.gaits import GaitSettings, gait_sequence, travelling
    from pipeline.generation.video_io import VideoMeta
    from pipeline.motion import Motion
    from pipeline.motion.lead_in import with_lead_in

    robot = go2.with_appearance("primitive")
    rng = np.random.default_rng(2005)  # the development set's pronk (bench/extraction.py, "gait: pronk")
    gait = gait_sequence(robot, rng, GaitSettings(fps=24.0, seconds=2.0, turn_rate=(-1.0, 1.0)), pattern="pronk")
    clip, _ = with_lead_in(Motion(travelling(gait, rng.uniform(0.5, 2.0), 24.0), 24.0), robot.default_state())
    truth = clip.states
    made = film(robot, clip, robot.canonical_camera, tmp_path)
    result = extract(robot, KeypointDetector(DEFAULT_CHECKPOINT), made.video, VideoMeta.read(tmp_path / "video.json"))
    root_cm = 100 * np.linalg.norm(result.fit.frame_states[:, :3] - truth[:, :3], axis=1)
    assert root_cm.max() < 30.0 and np.median(root_cm) < 10.0, root_cm.round(0)


def test_a_spins_fast_steps_keep_their_height_so_its_feet_do_not_read_as_skating(go2):
    """A spin steps round in 5-frame steps. A quadratic acceleration penalty flattened each step under the pre-check's
    contact height, so a good spin's feet slid 30-40 cm along the floor; the robust one (``smooth_huber``) spares a
    step's peak, and the fit of the same landmarks passes."""
    from pipeline.tracking.feasibility import check_reference

    spin = parse_prompt("spin around in a full circle to the right quickly")
    truth = resample(Choreographer(go2)(spin, seed=7).motion, 24.0)
    fk = ForwardKinematics(go2, dtype=torch.float64)
    pixels = go2.canonical_camera.project_np(fk.landmarks(torch.tensor(truth.states)).numpy())
    pixels += np.random.default_rng(7).normal(scale=1.0, size=pixels.shape)
    confidence = np.ones(pixels.shape[:2])
    fits = {
        name: KinematicFitter(go2, settings).fit(pixels, confidence, go2.canonical_camera, fps=24.0)
        for name, settings in (("robust", FitSettings()), ("quadratic", FitSettings(smooth_huber=1e9)))
    }
    stand_z = float(fk.feet(torch.as_tensor(go2.default_state()))[:, 2].mean())
    height = lambda states: fk.feet(torch.tensor(states))[..., 2].numpy() - stand_z  # noqa: E731
    stepping = height(truth.states) > 0.03  # (T, 4): a foot in the air, mid-step
    lift = {name: height(f.frame_states)[stepping].mean() for name, f in fits.items()}
    true_lift = height(truth.states)[stepping].mean()
    assert lift["robust"] > 0.75 * true_lift > lift["quadratic"], (lift, true_lift)
    robust, quadratic = (check_reference(go2, fits[name].motion) for name in ("robust", "quadratic"))
    assert robust.passed, robust.reason
    assert not quadratic.passed and "skating" in quadratic.reason
    mpjpe = {name: _errors(f.frame_states, truth.states)[0] for name, f in fits.items()}
    assert mpjpe["robust"] < mpjpe["quadratic"], mpjpe


def test_a_robust_smoothing_threshold_must_be_positive():
    with pytest.raises(ValueError, match="smooth_huber"):
        FitSettings(smooth_huber=0.0)  # every acceleration weight would be 0: no smoothing at all
