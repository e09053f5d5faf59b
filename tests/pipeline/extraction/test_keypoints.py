"""Synthetic keypoint data and the heatmap model: labels that match the renders, a training loop that
learns, checkpoints that carry their landmark set, inference that follows a clip."""

from __future__ import annotations

import json
from dataclasses import asdict, replace

import mujoco
import numpy as np
import pytest
import torch

from pipeline.extraction.keypoints import (
    HeatmapNet,
    KeypointDataset,
    KeypointDetector,
    ModelConfig,
    TrainSettings,
    decode,
    target_heatmaps,
    train,
)
from pipeline.extraction.synthetic import DEFECTS, SynthSettings, degrade, make_dataset

TINY = dict(widths=(8, 16, 32, 64), blocks=(1, 1, 1, 1), head=32)


@pytest.fixture(scope="module")
def dataset_dir(go2, tmp_path_factory):
    return make_dataset(go2, tmp_path_factory.mktemp("kp"), SynthSettings(count=48, seed=2, crop=128))


def test_the_dataset_labels_every_landmark_with_visibility(go2, dataset_dir):
    data = KeypointDataset(dataset_dir)
    assert data.images.shape == (48, 128, 128, 3)
    assert data.keypoints.shape == (48, len(go2.description.landmarks), 2)
    assert data.info["landmarks"] == list(go2.description.landmark_names)
    assert 0.5 < data.visible.mean() < 0.98  # most landmarks are seen, some are hidden by the body
    # A visible landmark, mapped from its crop back into the frame, lies on the robot in a fresh render of the
    # sample's pose, camera and look (colours and defects aside: they are random).
    from pipeline.generation.render import SceneRenderer
    from pipeline.robot.camera import Camera

    annotations = np.load(dataset_dir / "annotations.npz")
    for i in range(8):
        robot = go2.with_appearance(data.info["looks"][i])
        with SceneRenderer(robot, Camera.from_dict(data.info["cameras"][i])) as renderer:
            seg = renderer.segment(annotations["states"][i].astype(np.float64))
        on_robot = {g for g in range(robot.model.ngeom) if robot.model.geom_bodyid[g] in set(robot.body_ids)}
        x0, y0, side, _ = annotations["boxes"][i]
        frame_px = data.keypoints[i] * side / 128 + [x0, y0]
        for k in np.flatnonzero(data.visible[i]):
            u, v = frame_px[k].astype(int)
            window = seg[max(v - 2, 0) : v + 3, max(u - 2, 0) : u + 3].reshape(-1, 2)
            assert set(window[window[:, 1] == mujoco.mjtObj.mjOBJ_GEOM, 0].tolist()) & on_robot, (i, k)


def test_the_dataset_is_the_same_whatever_the_number_of_rendering_processes(go2, tmp_path, monkeypatch):
    import pipeline.extraction.synthetic as synthetic

    monkeypatch.setattr(synthetic, "SHARD", 6)  # only this process cuts shards: the workers are handed theirs
    settings = SynthSettings(count=14, seed=3, crop=64)
    one, two = (make_dataset(go2, tmp_path / str(n), settings, workers=n) for n in (1, 2))
    a, b = np.load(one / "annotations.npz"), np.load(two / "annotations.npz")
    for key in ("keypoints", "visible", "boxes", "states"):
        np.testing.assert_array_equal(a[key], b[key])
    assert json.loads((one / "info.json").read_text()) == json.loads((two / "info.json").read_text())
    shard_poses = [set(map(tuple, a["states"][i : i + 6, 7:].round(6))) for i in (0, 6)]
    assert not shard_poses[0] & shard_poses[1]  # shards draw their own poses, not one another's
    for i in (0, 6, 13):
        assert (one / f"images/{i:06d}.jpg").read_bytes() == (two / f"images/{i:06d}.jpg").read_bytes()


def test_the_dataset_shows_both_looks_of_a_built_in_robot(dataset_dir):
    looks = KeypointDataset(dataset_dir).info["looks"]
    assert len(looks) == 48 and set(looks) == {"mesh", "primitive"}
    assert 0.4 < looks.count("mesh") / 48 < 0.8  # SynthSettings.mesh_share of them: the real robot's look


def test_low_resolution_frames_give_the_same_labels_with_less_detail(go2, tmp_path):
    """A frame made smaller before its crop, as a half-size video is, is the same sample upsampled: its labels are
    unchanged and its crop holds less fine detail."""
    import cv2

    settings = SynthSettings(count=6, seed=4, crop=128, defect_share=0.0, low_res_scale=(0.4, 0.5))
    full, low = (make_dataset(go2, tmp_path / str(share), replace(settings, low_res_share=share)) for share in (0, 1))
    a, b = np.load(full / "annotations.npz"), np.load(low / "annotations.npz")
    for key in ("keypoints", "visible", "boxes", "states"):
        np.testing.assert_array_equal(a[key], b[key])

    def detail(folder, i):
        grey = cv2.imread(str(folder / f"images/{i:06d}.jpg"), cv2.IMREAD_GRAYSCALE).astype(np.float64)
        return cv2.Laplacian(grey, cv2.CV_64F).var()

    assert all(detail(low, i) < 0.7 * detail(full, i) for i in range(6))


@pytest.mark.parametrize("kind", DEFECTS)
def test_each_defect_changes_the_frame_and_an_occluder_hides_what_it_covers(kind):
    rng = np.random.default_rng(3)
    image = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    image[40:80, 50:110] = 200  # "the robot"
    pixels = np.stack(np.meshgrid(np.arange(52, 110, 4), np.arange(42, 80, 4)), -1).reshape(-1, 2).astype(float)
    out, unoccluded = degrade(image, pixels, rng, kinds=(kind,))
    assert out.shape == image.shape and out.dtype == np.uint8 and (out != image).any()
    if kind == "occlude":
        covered = (out[pixels[:, 1].astype(int), pixels[:, 0].astype(int)] != image[40, 50]).any(-1)
        assert not unoccluded.all() and (unoccluded == ~covered).all()
    else:
        assert unoccluded.all()


def test_decode_finds_subpixel_peaks():
    kp = np.array([[[10.3, 20.7], [5.0, 5.0]]], dtype=np.float32)
    heat = target_heatmaps(torch.as_tensor(kp), torch.ones(1, 2), 32)
    pixels, conf = decode(heat)
    np.testing.assert_allclose(pixels / 4 - 0.5, kp, atol=0.15)
    assert (conf > 0.9).all()


def test_training_lowers_the_loss_and_checkpoints_round_trip(dataset_dir, tmp_path):
    data = KeypointDataset(dataset_dir)
    config = ModelConfig(landmarks=20, crop=128, **TINY)
    losses: list[float] = []
    ckpt = train(
        data,
        tmp_path,
        TrainSettings(steps=40, batch=16, checkpoint_every=20, learning_rate=3e-3),
        config,
        progress=lambda step, total, loss: losses.append(loss),
    )
    assert np.mean(losses[-8:]) < 0.7 * np.mean(losses[:8])
    detector = KeypointDetector(ckpt)
    assert detector.landmarks == data.info["landmarks"] and detector.config.crop == 128
    pixels, conf = detector.detect_crops(data.images[:3])
    assert pixels.shape == (3, 20, 2) and conf.shape == (3, 20)
    again = train(data, tmp_path, TrainSettings(steps=40, batch=16), config)  # resumes: nothing left to do
    final = torch.load(again, weights_only=True)
    assert final["step"] == 40
    # The final checkpoint is float16 and says how it was made: the data's settings and the training's.
    assert all(v.dtype == torch.float16 for v in final["model"].values() if v.is_floating_point())
    assert final["trained"]["data"] == data.info["settings"] and final["trained"]["batch"] == 16
    assert "optimizer" not in final


def test_the_detector_finds_what_the_model_it_loads_finds(tmp_path):
    """Inference folds each batch norm into its convolution (and lays the CPU's tensors out channels-last): the
    landmarks are the checkpoint's model's own."""
    from pipeline.extraction.keypoints import save_checkpoint

    torch.manual_seed(0)
    model = HeatmapNet(ModelConfig(landmarks=20, crop=128, **TINY))
    for norm in (m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)):  # statistics a run would learn
        norm.running_mean.uniform_(-0.5, 0.5), norm.running_var.uniform_(0.5, 2.0)
        norm.weight.data.uniform_(0.5, 1.5), norm.bias.data.uniform_(-0.2, 0.2)
    save_checkpoint(tmp_path / "m.pt", model, [f"l{i}" for i in range(20)])
    crops = np.random.default_rng(0).integers(0, 256, (4, 128, 128, 3), dtype=np.uint8)
    with torch.no_grad():
        expected = decode(model.eval()(torch.as_tensor(crops).permute(0, 3, 1, 2).float() / 255.0))
    pixels, confidence = KeypointDetector(tmp_path / "m.pt").detect_crops(crops)
    np.testing.assert_allclose(pixels, expected[0], atol=1e-3)
    np.testing.assert_allclose(confidence, expected[1], atol=1e-5)


def test_tracking_a_clip_returns_landmarks_for_every_frame(go2, dataset_dir, tmp_path):
    model = HeatmapNet(ModelConfig(landmarks=20, crop=128, **TINY))
    from pipeline.extraction.keypoints import save_checkpoint

    save_checkpoint(tmp_path / "m.pt", model, list(go2.description.landmark_names))
    detector = KeypointDetector(tmp_path / "m.pt")
    frames = np.zeros((5, 480, 832, 3), dtype=np.uint8)
    first = np.random.default_rng(0).uniform([300, 150], [500, 350], size=(20, 2))
    kp, conf = detector.track(frames, first)
    assert kp.shape == (5, 20, 2) and conf.shape == (5, 20) and np.isfinite(kp).all()


def test_the_built_in_model_says_how_it_was_made():
    from pipeline.extraction.weights import DEFAULT_CHECKPOINT

    state = torch.load(DEFAULT_CHECKPOINT, weights_only=True)
    trained = state["trained"]  # written by `unimo keypoints train`: the README's recipe, remade from this
    assert trained["data"]["count"] > 0 and trained["steps"] == state["step"] and trained["stored"] == "float16"
    # The data code's defaults are the ones it was made with (the README's recipe names only count, seed and crop).
    defaults = json.loads(json.dumps(asdict(SynthSettings())))
    named = ("count", "seed", "crop")
    assert {k: v for k, v in trained["data"].items() if k not in named} == {
        k: v for k, v in defaults.items() if k not in named
    }
    assert all(v.dtype == torch.float16 for v in state["model"].values() if v.is_floating_point())


@pytest.mark.parametrize("batch", [1, 4])
def test_the_built_in_model_finds_the_landmarks_of_a_render(go2, batch):
    """One crop at a time, each following the frame before, or a few at once (crops lagging a batch)."""
    from pipeline.extraction.weights import DEFAULT_CHECKPOINT
    from pipeline.generation.choreography import Choreographer
    from pipeline.generation.render import SceneRenderer
    from pipeline.prompts.proposal import parse_prompt
    from pipeline.robot.kinematics import ForwardKinematics

    detector = KeypointDetector(DEFAULT_CHECKPOINT)
    assert detector.landmarks == list(go2.description.landmark_names)
    motion = Choreographer(go2)(parse_prompt("wave your left paw"), seed=5).motion
    states = motion.states[:: max(1, motion.num_frames // 12)]
    fk = ForwardKinematics(go2, dtype=torch.float64)
    truth = go2.canonical_camera.project_np(fk.landmarks(torch.tensor(states)).numpy())
    with SceneRenderer(go2) as renderer:
        frames = np.stack([renderer.render(s) for s in states])
    found, confidence = detector.track(frames, truth[0], batch=batch)
    error = np.linalg.norm(found - truth, axis=-1)
    confident = confidence > 0.5
    assert confident.mean() > 0.8
    assert np.median(error[confident]) < 3.0, f"median error {np.median(error[confident]):.1f} px"


def test_batched_crops_follow_a_robot_that_crosses_a_batch_s_width_of_frame(go2):
    """Frames go through the model a batch at a time, in fewer forwards than frames (what a GPU needs), and a
    robot sliding 2.6 cm a frame (9 px, 108 px a batch) is found as well as one crop at a time finds it."""
    from pipeline.extraction.weights import DEFAULT_CHECKPOINT
    from pipeline.generation.render import SceneRenderer
    from pipeline.robot.kinematics import ForwardKinematics

    detector = KeypointDetector(DEFAULT_CHECKPOINT)
    states = np.tile(go2.default_state(), (24, 1))
    states[:, 1] += np.linspace(-0.3, 0.3, len(states))  # sideways across the canonical view
    fk = ForwardKinematics(go2, dtype=torch.float64)
    truth = go2.canonical_camera.project_np(fk.landmarks(torch.tensor(states)).numpy())
    with SceneRenderer(go2) as renderer:
        frames = np.stack([renderer.render(s) for s in states])
    forwards = []
    detect_crops = detector.detect_crops
    detector.detect_crops = lambda crops: forwards.append(len(crops)) or detect_crops(crops)
    errors = {}
    for batch in (1, 12):
        forwards.clear()
        found, confidence = detector.track(frames, truth[0], batch=batch)
        assert (confidence > 0.5).mean() > 0.95
        errors[batch] = np.median(np.linalg.norm(found - truth, axis=-1))
        # Batches of 12: the robot followed on frames 0, 2, … 22 and 23, then every frame in two batches.
        assert len(forwards) == (len(frames) if batch == 1 else 13 + 2), forwards
    assert errors[12] < 3.0 and errors[12] < 1.5 * errors[1], errors


@pytest.mark.parametrize("batch", [1, 16])
def test_crops_keep_up_with_a_robot_that_runs(go2, batch):
    """Each crop is moved on by the robot's image velocity, so a robot crossing the view at 10 cm a frame (2.4 m/s
    at 24 fps, 65 px a frame) stays centred in its crops. Cropped where it was a frame before, it fell out of them
    (median 6.1 px, a fifth of the landmarks unsure); batches cropped by a guess a batch old lost 16 % of the
    frames at a third of that speed. Batches now follow the robot a crop at a time on every other frame."""
    from pipeline.extraction.weights import DEFAULT_CHECKPOINT
    from pipeline.generation.render import SceneRenderer
    from pipeline.robot.kinematics import ForwardKinematics

    detector = KeypointDetector(DEFAULT_CHECKPOINT)
    states = np.tile(go2.default_state(), (16, 1))
    states[:, 1] += 0.10 * (np.arange(16) - 2).clip(0)  # stands for two frames, then runs sideways
    states[:, 1] -= states[-1, 1] / 2
    fk = ForwardKinematics(go2, dtype=torch.float64)
    truth = go2.canonical_camera.project_np(fk.landmarks(torch.tensor(states)).numpy())
    with SceneRenderer(go2) as renderer:
        frames = np.stack([renderer.render(s) for s in states])
    found, confidence = detector.track(frames, truth[0], batch=batch)
    assert (confidence > 0.5).mean() > 0.95
    assert np.median(np.linalg.norm(found - truth, axis=-1)) < 3.0


@pytest.mark.parametrize("batch", [1, 8])
def test_clips_tracked_together_are_tracked_as_each_alone_in_one_clip_s_sequential_forwards(go2, batch):
    """A pack's clips share forwards: the frames each follows one at a time go through the model together (a crop
    of each clip), and the batched passes take crops of any clips. Each clip's landmarks are its own alone."""
    from pipeline.extraction.weights import DEFAULT_CHECKPOINT
    from pipeline.generation.render import SceneRenderer
    from pipeline.robot.kinematics import ForwardKinematics

    detector = KeypointDetector(DEFAULT_CHECKPOINT)
    fk = ForwardKinematics(go2, dtype=torch.float64)
    clips, firsts = [], []
    with SceneRenderer(go2) as renderer:
        for frames, step in ((14, 0.03), (9, -0.05), (0, 0.0)):  # two robots crossing the view, and an empty clip
            states = np.tile(go2.default_state(), (frames, 1))
            states[:, 1] += step * (np.arange(frames) - frames / 2)
            firsts.append(go2.canonical_camera.project_np(fk.landmarks(torch.tensor(go2.default_state())).numpy()))
            clips.append(np.stack([renderer.render(s) for s in states]) if frames else np.zeros((0, 480, 832, 3)))
    forwards = []
    detect_crops = detector.detect_crops
    detector.detect_crops = lambda crops: forwards.append(len(crops)) or detect_crops(crops)
    alone = [detector.track(frames, first, batch=batch) for frames, first in zip(clips, firsts, strict=True)]
    forwards.clear()
    together = detector.track_many(clips, firsts, batch=batch)
    for (k, c), (k_alone, c_alone) in zip(together, alone, strict=True):
        # The same to rounding: a forward of several crops sums in another order than a forward of one (0.2 px
        # seen on this CPU, each frame's crop placed by the landmarks before it).
        assert k.shape == k_alone.shape and c.shape == c_alone.shape
        np.testing.assert_allclose(k, k_alone, atol=0.5)
        np.testing.assert_allclose(c, c_alone, atol=0.02)
    # One crop a frame: the longer clip's 14 forwards. Batches of 8: its 8 located frames (0, 2, … 12, 13), then
    # the 23 frames of both clips in three forwards.
    assert len(forwards) == (14 if batch == 1 else 8 + 3), forwards


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))  # unpickling this would create the marker file


def test_a_checkpoint_that_would_run_code_is_refused_before_it_runs(tmp_path):
    import pickle

    from pipeline.extraction.keypoints import KeypointDetector

    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.pt"
    torch.save({"format": "unimo.keypoint-model/1", "config": _Payload(marker)}, evil)
    with pytest.raises(pickle.UnpicklingError):
        KeypointDetector(evil)
    assert not marker.exists()
