"""Keypoint training data the project makes itself: renders with known 2D landmarks and visibility.

Poses mix frames of choreographed behaviours, of fast procedural gaits and uniform joint-limit samples; the
camera jitters around the canonical view (position, focal length, now and then cutting the robot at the frame's edge).
What a video model may draw is randomised: the robot's look (a built-in robot is rendered with its meshes
or its primitives), light, floor and shell colours, light direction, floor reflection, and the image's
defects (motion blur, defocus, sensor noise, JPEG artefacts, occluding shapes) and resolution (a share of the
frames is made smaller before its defects, as a lower-resolution video is, so that the crop is upsampled). Each
sample is a top-down crop around the robot (as the keypoint model sees it at inference), stored as a JPEG, with landmark
pixels in crop coordinates, visibility (inside the image, not hidden by another body, from a
segmentation render, nor by an occluding shape) and the crop box in the full frame.

Layout on disk: ``images/000000.jpg …``, ``annotations.npz`` (keypoints (N, K, 2), visible (N, K),
boxes (N, 4)), ``info.json`` (landmark names, crop size, robot, seed, counts, each sample's camera and look).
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
from pipeline.generation.gaits import gait_sequence
from pipeline.generation.render import SceneRenderer
from pipeline.process_pool import map_in_processes
from pipeline.prompts.grammar import GrammarProposer
from pipeline.robot.camera import Camera
from pipeline.robot.description import APPEARANCES, CameraSpec
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot

CROP = 256


@dataclass(frozen=True)
class SynthSettings:
    count: int = 2000
    seed: int = 0
    crop: int = CROP
    choreographed_share: float = 0.35
    # Fast procedural gaits (pipeline/generation/gaits.py); the rest: joints uniform in limits. 0.45, not 0.25: the
    # legs of a running robot are what the detector takes for each other (bench/README.md, "A running robot").
    gait_share: float = 0.45
    padding: tuple[float, float] = (1.15, 1.5)  # crop side = box side × this
    # The crop's centre off the landmarks' by this share of their extent (standard deviation): a crop at inference
    # is placed from the frame before, and a bouncing or turning robot is a few percent off it.
    centre_jitter: float = 0.05
    mesh_share: float = 0.6  # of a built-in robot's samples, rendered with its meshes; the rest with primitives
    defect_share: float = 0.5  # samples given one or more image defects
    truncated_share: float = 0.1  # views aimed off the robot, so that part of it leaves the frame
    # Frames made smaller by a factor in ``low_res_scale`` before their defects and crop: half-size videos (the quick
    # preset's, a video model's 480p) give upsampled crops, which full-size renders never showed the model
    # (bench/README.md, "Low-resolution crops").
    low_res_share: float = 0.3
    low_res_scale: tuple[float, float] = (0.35, 0.8)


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
    """Light, floor and robot colours and the floor's reflection: changed in place on the model, restored with
    reset(). Shell tints range from the real Go2's grey and silver to near white and dark grey."""

    def __init__(self, model: mujoco.MjModel, rng: np.random.Generator):
        self.model, self.rng = model, rng
        self.saved = (model.light_diffuse.copy(), model.light_dir.copy(), model.mat_rgba.copy(),
                      model.mat_reflectance.copy())  # fmt: skip

    def apply(self) -> None:
        m, rng = self.model, self.rng
        m.light_diffuse[:] = self.saved[0] * rng.uniform(0.5, 1.5, size=(m.nlight, 1)) * rng.uniform(0.85, 1.15, 3)
        direction = self.saved[1] + rng.normal(scale=0.35, size=self.saved[1].shape)
        m.light_dir[:] = direction / np.linalg.norm(direction, axis=1, keepdims=True)
        tint = rng.uniform(0.92, 1.08, size=(m.nmat, 3)) * rng.uniform(0.6, 1.15, size=(m.nmat, 1))
        m.mat_rgba[:, :3] = np.clip(self.saved[2][:, :3] * tint, 0, 1)
        m.mat_reflectance[:] = self.saved[3] * rng.choice([0.0, 1.0, 1.5], size=m.nmat)

    def reset(self) -> None:
        m = self.model
        m.light_diffuse[:], m.light_dir[:], m.mat_rgba[:], m.mat_reflectance[:] = self.saved


DEFECTS = ("motion", "defocus", "noise", "jpeg", "occlude")


def degrade(
    image: np.ndarray, pixels: np.ndarray, rng: np.random.Generator, kinds: tuple[str, ...] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A video's defects on a rendered frame (``kinds``, default one or two of ``DEFECTS`` at random); returns it
    and which landmarks stay unoccluded. Motion blur, defocus, sensor noise, JPEG artefacts and an occluding shape
    over part of the robot."""
    out = image.copy()
    unoccluded = np.ones(len(pixels), dtype=bool)
    if kinds is None:
        kinds = tuple(rng.choice(DEFECTS, size=rng.integers(1, 3), replace=False))
    for kind in kinds:
        if kind == "motion":
            length = int(rng.integers(3, 12))
            kernel = np.zeros((length, length), np.float32)
            kernel[length // 2] = 1.0 / length
            turn = cv2.getRotationMatrix2D((length / 2 - 0.5, length / 2 - 0.5), float(rng.uniform(0, 180)), 1.0)
            kernel = cv2.warpAffine(kernel, turn, (length, length))
            out = cv2.filter2D(out, -1, kernel / max(kernel.sum(), 1e-6))
        elif kind == "defocus":
            out = cv2.GaussianBlur(out, (0, 0), float(rng.uniform(0.8, 2.5)))
        elif kind == "noise":
            out = np.clip(out + rng.normal(scale=rng.uniform(3, 12), size=out.shape), 0, 255).astype(np.uint8)
        elif kind == "jpeg":
            _, data = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(15, 60))])
            out = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        else:
            lo, hi = pixels.min(axis=0), pixels.max(axis=0)
            center = lo + rng.uniform(0, 1, 2) * (hi - lo)
            axes = (hi - lo).max() * rng.uniform(0.08, 0.25, 2)
            mask = np.zeros(out.shape[:2], np.uint8)
            cv2.ellipse(mask, (int(center[0]), int(center[1])), (int(axes[0]), int(axes[1])),
                        float(rng.uniform(0, 180)), 0, 360, 1, -1)  # fmt: skip
            out[mask.astype(bool)] = rng.integers(0, 256, 3)
            inside = (pixels >= 0).all(-1) & (pixels[:, 0] < mask.shape[1]) & (pixels[:, 1] < mask.shape[0])
            xy = np.clip(pixels.astype(int), 0, [mask.shape[1] - 1, mask.shape[0] - 1])
            unoccluded &= ~(inside & mask[xy[:, 1], xy[:, 0]].astype(bool))
    return out, unoccluded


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
        near.discard(0)  # the world body: its floor is not a landmark on the root body
        visible[k] = any(int(m.geom_bodyid[g]) in near for g in geoms if g >= 0)
    return visible


SHARD = 250  # samples rendered with one seed stream: fixed, so that the data do not depend on the worker count


@dataclass
class _Shard:
    keypoints: np.ndarray
    visible: np.ndarray
    boxes: np.ndarray
    states: np.ndarray
    cameras: list[dict]
    looks: list[str]


def make_dataset(
    robot: Robot,
    out_dir: Path,
    settings: SynthSettings = SynthSettings(),
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
) -> Path:
    """Render ``settings.count`` samples into ``out_dir``, in shards of ``SHARD`` spread over ``workers``
    processes; each shard's seed comes from ``settings.seed``, so any worker count makes the same data."""
    out_dir = Path(out_dir)
    (out_dir / "images").mkdir(parents=True, exist_ok=True)
    starts = range(0, settings.count, SHARD)
    seeds = np.random.SeedSequence(settings.seed).spawn(len(starts))
    shards = [(start, min(SHARD, settings.count - start), seed) for start, seed in zip(starts, seeds, strict=True)]
    parts: list[_Shard] = []
    for part in map_in_processes(_ShardRenderer, (robot, settings, out_dir), shards, max(1, min(workers, len(shards)))):
        parts.append(part)
        if progress is not None:
            progress(sum(len(p.looks) for p in parts), settings.count)
    np.savez_compressed(
        out_dir / "annotations.npz",
        keypoints=np.concatenate([p.keypoints for p in parts]),
        visible=np.concatenate([p.visible for p in parts]),
        boxes=np.concatenate([p.boxes for p in parts]),
        states=np.concatenate([p.states for p in parts]).astype(np.float32),
    )
    info = {
        "format": "unimo.keypoints/1",
        "robot": robot.description.name,
        "count": settings.count,
        "landmarks": list(robot.description.landmark_names),
        "crop": settings.crop,
        "settings": asdict(settings),
        "cameras": [c for p in parts for c in p.cameras],
        "looks": [look for p in parts for look in p.looks],
    }
    (out_dir / "info.json").write_text(json.dumps(info))
    return out_dir


class _ShardRenderer:
    """Renders shards (first index, count, seed): writes their crops, returns their labels."""

    def __init__(self, robot: Robot, settings: SynthSettings, out_dir: Path):
        self.robot, self.settings, self.out_dir = robot, settings, out_dir
        self.fk = ForwardKinematics(robot, dtype=torch.float64)

    def __call__(self, shard: tuple[int, int, np.random.SeedSequence]) -> _Shard:
        start, count, seed = shard
        robot, settings = self.robot, self.settings
        rng = np.random.default_rng(seed)
        poses = _poses(robot, replace(settings, count=count), rng)
        spec = robot.description.camera
        out = _Shard(
            keypoints=np.zeros((count, len(robot.description.landmarks), 2), dtype=np.float32),
            visible=np.zeros((count, len(robot.description.landmarks)), dtype=bool),
            boxes=np.zeros((count, 4), dtype=np.float32),
            states=poses,
            cameras=[],
            looks=[],
        )
        renderers = {
            look: SceneRenderer(robot.with_appearance(look), _jittered(spec, settings, rng)) for look in _looks(robot)
        }
        randomisers = {look: _Randomiser(r.model, rng) for look, r in renderers.items()}
        for i, state in enumerate(poses):
            look = _pick_look(robot, settings, rng)
            renderer, randomiser = renderers[look], randomisers[look]
            camera = _jittered(spec, settings, rng)
            renderer.set_camera(camera)
            randomiser.apply()
            image = renderer.render(state)
            randomiser.reset()
            pixels = camera.project_np(self.fk.landmarks(torch.tensor(state)).numpy())
            seen = visibility(robot, renderer, state, pixels)
            # Both drawn always, so that the share changes only the images, not the poses and cameras after.
            scale, low = float(rng.uniform(*settings.low_res_scale)), rng.random() < settings.low_res_share
            scale = scale if low else 1.0
            if low:
                image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            if rng.random() < settings.defect_share:
                image, unoccluded = degrade(image, pixels * scale, rng)
                seen &= unoccluded
            extent = (pixels.max(0) - pixels.min(0)).max()
            box = crop_box(
                pixels, rng.uniform(*settings.padding), rng.normal(scale=settings.centre_jitter * extent, size=2)
            )
            crop = crop_image(image, box * scale, settings.crop)
            name = str(self.out_dir / "images" / f"{start + i:06d}.jpg")
            cv2.imwrite(name, crop[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 92])
            out.keypoints[i] = (pixels - box[:2]) * settings.crop / box[2]
            inside = (out.keypoints[i] >= 0).all(-1) & (out.keypoints[i] < settings.crop).all(-1)
            out.visible[i] = seen & inside
            out.boxes[i] = box
            out.cameras.append(camera.to_dict())
            out.looks.append(look)
        for renderer in renderers.values():
            renderer.close()
        return out


def _looks(robot: Robot) -> tuple[str, ...]:
    return APPEARANCES if robot.builtin else (robot.description.appearance,)


def _pick_look(robot: Robot, settings: SynthSettings, rng: np.random.Generator) -> str:
    looks = _looks(robot)
    if len(looks) == 1:
        return looks[0]
    return "mesh" if rng.random() < settings.mesh_share else "primitive"


def _jittered(spec: CameraSpec, settings: SynthSettings, rng: np.random.Generator) -> Camera:
    """A camera near the canonical one, with another focal length: the views the keypoint model must handle;
    now and then aimed aside, so that the robot is cut by the frame's edge."""
    lookat = np.asarray(spec.lookat) + rng.normal(scale=[0.08, 0.08, 0.03])
    if rng.random() < settings.truncated_share:
        lookat[:2] += rng.choice([-1, 1], 2) * rng.uniform(0.25, 0.45, 2)
    return Camera.from_spec(
        replace(
            spec,
            azimuth=spec.azimuth + float(rng.uniform(-25, 25)),
            elevation=float(np.clip(spec.elevation + rng.uniform(-12, 10), -45, -3)),
            distance=spec.distance * float(rng.uniform(0.8, 1.3)),
            fovy=spec.fovy * float(rng.uniform(0.85, 1.2)),
            lookat=tuple(float(x) for x in lookat),
        )
    )


def _poses(robot: Robot, settings: SynthSettings, rng: np.random.Generator) -> np.ndarray:
    n_chor = int(settings.count * settings.choreographed_share)
    n_gait = int(settings.count * settings.gait_share)
    states = np.tile(robot.default_state(), (settings.count, 1))
    if n_chor:
        choreographer = Choreographer(robot)
        frames = []
        # A pool of choreographed frames (≈100 per program, at most 150 programs: choreography is the slow part).
        proposals = GrammarProposer().propose(min(150, max(1, n_chor // 100)), seed=int(rng.integers(1 << 30)))
        for proposal in proposals:
            motion = choreographer(proposal, seed=int(rng.integers(1 << 30))).motion
            frames.append(motion.states[rng.choice(motion.num_frames, size=min(100, motion.num_frames))])
        pool = np.concatenate(frames)
        states[:n_chor] = pool[rng.choice(len(pool), size=n_chor)]
    if n_gait:
        fk = ForwardKinematics(robot, dtype=torch.float64)
        gaits = [gait_sequence(robot, rng, fk=fk) for _ in range(-(-n_gait // 20))]
        # 20 frames of each gait, so that many patterns, rates and headings are seen.
        pool = np.concatenate([g[rng.choice(len(g), 20)] for g in gaits])
        states[n_chor : n_chor + n_gait] = pool[:n_gait]
    lo, hi = robot.joint_limits.T
    first = n_chor + n_gait
    n_rand = settings.count - first
    states[first:, 7:] = rng.uniform(lo, hi, size=(n_rand, 12))
    yaw = rng.uniform(-np.pi, np.pi, size=n_rand)
    tilt = rng.normal(scale=0.15, size=(n_rand, 2))
    axis_angle = np.stack([tilt[:, 0], tilt[:, 1], yaw], 1)
    states[first:, 3:7] = rot.np_apply(rot.exp, axis_angle)
    states[first:, 2] = rng.uniform(0.15, 0.4, size=n_rand)
    states[first:, :2] = rng.normal(scale=0.1, size=(n_rand, 2))
    return states
