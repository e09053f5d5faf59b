"""Keypoint training data the project makes itself: renders with known 2D landmarks and visibility.

Poses mix uniform joint-limit samples with frames of choreographed behaviours; the camera jitters
around the canonical view; light, floor and robot colours are randomised. Each sample is a top-down
crop around the robot (as the keypoint model sees it at inference), stored as a JPEG, with landmark
pixels in crop coordinates, visibility (inside the image and not hidden by another body, from a
segmentation render) and the crop box in the full frame.

Layout on disk: ``images/000000.jpg …``, ``annotations.npz`` (keypoints (N, K, 2), visible (N, K),
boxes (N, 4)), ``info.json`` (landmark names, crop size, robot, seed, counts).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import cv2
import mujoco
import numpy as np
import torch

from pipeline import rotations as rot
from pipeline.generation.choreography import Choreographer
from pipeline.generation.render import SceneRenderer
from pipeline.prompts.grammar import GrammarProposer
from pipeline.robot.camera import Camera
from pipeline.robot.description import CameraSpec
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot

CROP = 256


@dataclass(frozen=True)
class SynthSettings:
    count: int = 2000
    seed: int = 0
    crop: int = CROP
    choreographed_share: float = 0.6  # the rest: joints uniform inside their limits
    padding: tuple[float, float] = (1.15, 1.5)  # crop side = box side × this


def crop_box(points: np.ndarray, scale: float, center_jitter: np.ndarray | None = None) -> np.ndarray:
    """A square box (x0, y0, side, side) around 2D points, enlarged by `scale`."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = (lo + hi) / 2 + (0 if center_jitter is None else center_jitter)
    side = max(hi - lo) * scale + 8
    return np.array([center[0] - side / 2, center[1] - side / 2, side, side])


def crop_image(image: np.ndarray, box: np.ndarray, size: int) -> np.ndarray:
    """Resample the box to size × size (pixels outside the frame become black)."""
    x0, y0, side, _ = box
    scale = size / side
    affine = np.array([[scale, 0, -x0 * scale], [0, scale, -y0 * scale]])
    return cv2.warpAffine(image, affine, (size, size), flags=cv2.INTER_AREA, borderValue=(0, 0, 0))


class _Randomiser:
    """Light, floor and robot colours: changed in place on the model, restored with reset()."""

    def __init__(self, model: mujoco.MjModel, rng: np.random.Generator):
        self.model, self.rng = model, rng
        self.saved = (model.light_diffuse.copy(), model.mat_rgba.copy())

    def apply(self) -> None:
        m, rng = self.model, self.rng
        m.light_diffuse[:] = self.saved[0] * rng.uniform(0.6, 1.4, size=(m.nlight, 1))
        tint = rng.uniform(0.8, 1.2, size=(m.nmat, 3))
        m.mat_rgba[:, :3] = np.clip(self.saved[1][:, :3] * tint, 0, 1)

    def reset(self) -> None:
        self.model.light_diffuse[:], self.model.mat_rgba[:] = self.saved[0], self.saved[1]


def visibility(robot: Robot, renderer: SceneRenderer, state: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """A landmark is visible where the segmentation shows its own body (or a body it touches) at its pixel."""
    seg = renderer.segment(state)
    h, w = seg.shape[:2]
    m = renderer.model
    visible = np.zeros(len(pixels), dtype=bool)
    for k, (u, v) in enumerate(pixels):
        x, y = int(u), int(v)
        if not (0 <= x < w and 0 <= y < h):
            continue
        window = seg[max(0, y - 1) : y + 2, max(0, x - 1) : x + 2].reshape(-1, 2)
        geoms = window[window[:, 1] == int(mujoco.mjtObj.mjOBJ_GEOM), 0]
        body = m.body(robot.description.landmarks[k].body).id
        near = {body, int(m.body_parentid[body])} | {b for b in range(m.nbody) if m.body_parentid[b] == body}
        visible[k] = any(int(m.geom_bodyid[g]) in near for g in geoms if g >= 0)
    return visible


def make_dataset(
    robot: Robot,
    out_dir: Path,
    settings: SynthSettings = SynthSettings(),
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    out_dir = Path(out_dir)
    (out_dir / "images").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(settings.seed)
    fk = ForwardKinematics(robot, dtype=torch.float64)
    poses = _poses(robot, settings, rng)
    spec = robot.description.camera
    keypoints = np.zeros((settings.count, len(robot.description.landmarks), 2), dtype=np.float32)
    visible = np.zeros(keypoints.shape[:2], dtype=bool)
    boxes = np.zeros((settings.count, 4), dtype=np.float32)
    cameras = []
    renderer = SceneRenderer(robot, _jittered(spec, rng))
    randomiser = _Randomiser(renderer.model, rng)
    for i, state in enumerate(poses):
        camera = _jittered(spec, rng)
        renderer.set_camera(camera)
        randomiser.apply()
        image = renderer.render(state)
        pixels = camera.project_np(fk.landmarks(torch.tensor(state)).numpy())
        seen = visibility(robot, renderer, state, pixels)
        box = crop_box(pixels, rng.uniform(*settings.padding), rng.normal(scale=6, size=2))
        crop = crop_image(image, box, settings.crop)
        cv2.imwrite(str(out_dir / "images" / f"{i:06d}.jpg"), crop[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 92])
        keypoints[i] = (pixels - box[:2]) * settings.crop / box[2]
        inside = (keypoints[i] >= 0).all(-1) & (keypoints[i] < settings.crop).all(-1)
        visible[i] = seen & inside
        boxes[i] = box
        cameras.append(camera.to_dict())
        if progress is not None:
            progress(i + 1, settings.count)
    randomiser.reset()
    renderer.close()
    np.savez_compressed(
        out_dir / "annotations.npz", keypoints=keypoints, visible=visible, boxes=boxes, states=poses.astype(np.float32)
    )
    info = {
        "format": "unimo.keypoints/1",
        "robot": robot.description.name,
        "count": settings.count,
        "landmarks": list(robot.description.landmark_names),
        "crop": settings.crop,
        "settings": asdict(settings),
        "cameras": cameras,
    }
    (out_dir / "info.json").write_text(json.dumps(info))
    return out_dir


def _jittered(spec: CameraSpec, rng: np.random.Generator) -> Camera:
    """A camera near the canonical one: the views the keypoint model must handle."""
    return Camera.from_spec(
        replace(
            spec,
            azimuth=spec.azimuth + float(rng.uniform(-25, 25)),
            elevation=float(np.clip(spec.elevation + rng.uniform(-12, 10), -45, -3)),
            distance=spec.distance * float(rng.uniform(0.8, 1.3)),
            lookat=tuple(float(x) for x in np.asarray(spec.lookat) + rng.normal(scale=[0.08, 0.08, 0.03])),
        )
    )


def _poses(robot: Robot, settings: SynthSettings, rng: np.random.Generator) -> np.ndarray:
    n_chor = int(settings.count * settings.choreographed_share)
    states = np.tile(robot.default_state(), (settings.count, 1))
    if n_chor:
        choreographer = Choreographer(robot)
        frames = []
        # A pool of choreographed frames (≈100 per program, at most 150 programs: choreography is the slow part).
        for proposal in GrammarProposer().propose(min(150, max(1, n_chor // 100)), seed=settings.seed):
            motion = choreographer(proposal, seed=int(rng.integers(1 << 30))).motion
            frames.append(motion.states[rng.choice(motion.num_frames, size=min(100, motion.num_frames))])
        pool = np.concatenate(frames)
        states[:n_chor] = pool[rng.choice(len(pool), size=n_chor)]
    lo, hi = robot.joint_limits.T
    n_rand = settings.count - n_chor
    states[n_chor:, 7:] = rng.uniform(lo, hi, size=(n_rand, 12))
    yaw = rng.uniform(-np.pi, np.pi, size=n_rand)
    tilt = rng.normal(scale=0.15, size=(n_rand, 2))
    axis_angle = np.stack([tilt[:, 0], tilt[:, 1], yaw], 1)
    states[n_chor:, 3:7] = rot.np_apply(rot.exp, axis_angle)
    states[n_chor:, 2] = rng.uniform(0.15, 0.4, size=n_rand)
    states[n_chor:, :2] = rng.normal(scale=0.1, size=(n_rand, 2))
    return states
