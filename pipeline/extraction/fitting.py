"""Kinematic fitting: per-frame root pose and 12 joints from 2D landmarks seen by a known camera.

1. Root pose per frame from the landmarks that are rigid on the anchor body (PnP), frame 0 anchored
   to the canonical standing pose; orientations made continuous (no quaternion sign flips).
2. All frames at once in torch (CPU or GPU), as least squares solved by Levenberg–Marquardt over the whole
   clip (``banded_lm``): confidence-weighted robust reprojection error through the robot's forward
   kinematics and the pinhole camera, plus temporal smoothness, joint limits and the floor; then feet
   found in stance (low and still) are held on the floor without sliding, the smoothness made robust (Huber)
   from the first pass's accelerations, so that a fast step keeps its height.
   Between the two passes, left/right landmark pairs the detector swapped (a side view shows both
   legs of a pair on top of each other) are swapped back where the first pass explains them far better.

The result is resampled to the motion rate (50 Hz) and reports per-frame reprojection error in pixels.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import cv2
import numpy as np
import torch
from pydantic import ConfigDict

from pipeline import rotations as rot
from pipeline.extraction.banded_lm import Problem, minimise
from pipeline.motion import Motion
from pipeline.motion.resample import resample
from pipeline.robot.camera import Camera
from pipeline.robot.description import mirror_pairs
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot


@dataclass(frozen=True)
class FitSettings:
    __pydantic_config__ = ConfigDict(extra="forbid")

    # Levenberg–Marquardt steps at most, before and after feet are found planted; a fit stops sooner when a
    # step lowers the objective by less than ``tolerance`` of it (≈ 10 + 10 steps on a choreographed clip).
    iterations: int = 40
    contact_iterations: int = 30
    tolerance: float = 1e-4
    huber_px: float = 4.0  # robust reprojection: quadratic below, linear above
    # On root and joint accelerations (per frame², rad or m). 5e1, not more: mocap-speed motion was
    # over-smoothed at 2e3 (MPJPE 4.6–9.5° → 3.1–5.7° on the in-view mocap renders, bench/README.md).
    smooth_weight: float = 5e1
    # In the contact pass the acceleration term is robust (Huber, one reweighting from the first pass): a triple of
    # frames whose 19-D second difference is over this (per frame²) is penalised linearly, not quadratically. A fast
    # step's peak is spared: a spin's 6.6-cm, 5-frame foot lift was fitted 2–3 cm high by the quadratic term alone,
    # under the pre-check's contact height, so good spins read as skating (bench/README.md, "smoothing made robust").
    smooth_huber: float = 1e-2
    limit_weight: float = 1e4
    floor_weight: float = 1e4
    contact_weight: float = 3e3
    contact_height: float = 0.02  # m above the stance height: a foot this low and ...
    contact_speed: float = 0.15  # m/s ... this slow is planted
    # A root pose by PnP that moved faster than this from the last one kept is refused (the one before stays):
    # at a distance, a few pixels of landmark error can move a PnP solution metres between frames. Well above
    # what a quadruped's root reaches (the Go2 runs at up to ≈ 3.5 m/s).
    max_root_speed: float = 6.0
    min_confidence: float = 0.2  # below: the landmark is treated as unseen
    # A detected left/right pair is swapped back when that costs under this share of the error as
    # detected, and the error as detected is over swap_min_px (never for pairs the fit explains).
    swap_ratio: float = 0.5
    swap_min_px: float = 8.0
    output_fps: float = 50.0

    def __post_init__(self) -> None:
        if self.smooth_huber <= 0:
            raise ValueError("smooth_huber must be above 0 (per frame²; a large one keeps the term quadratic)")


@dataclass(frozen=True)
class ClipLandmarks:
    """What the fit reads of one clip: detected pixels (T, K, 2), their confidences (T, K), the video's rate."""

    keypoints: np.ndarray
    confidence: np.ndarray
    fps: float


@dataclass
class FitResult:
    motion: Motion  # at settings.output_fps
    frame_states: np.ndarray  # (T, 19) at the video rate
    reprojection_px: np.ndarray  # (T,) confidence-weighted mean error per frame
    confidences: np.ndarray  # (T, K)
    contact: np.ndarray  # (T, 4) feet held planted
    stats: dict[str, float] = field(default_factory=dict)

    @property
    def mean_px(self) -> float:
        return float(self.reprojection_px.mean())

    @property
    def max_px(self) -> float:
        return float(self.reprojection_px.max())


class KinematicFitter:
    def __init__(self, robot: Robot, settings: FitSettings | None = None, device: str = "cpu"):
        self.robot = robot
        self.settings = settings or FitSettings()
        self.device = device
        self.fk = ForwardKinematics(robot, dtype=torch.float64, device=device)
        d = robot.description
        stand = torch.as_tensor(robot.default_state(), device=device)
        # Landmarks fixed on the anchor body give the root pose by PnP.
        self.rigid = np.array([i for i, lm in enumerate(d.landmarks) if self._rigid_on_anchor(lm)])
        poses = self.fk(stand)
        lm_world = self.fk.landmarks(stand).cpu().numpy()
        anchor_pos = poses.pos[robot.anchor_index].cpu().numpy()
        anchor_quat = poses.quat[robot.anchor_index].cpu().numpy()
        self.rigid_body = rot.np_apply(
            rot.rotate_inverse, np.tile(anchor_quat, (len(self.rigid), 1)), lm_world[self.rigid] - anchor_pos
        )
        self.contact_z = float(self.fk.feet(stand)[:, 2].mean())
        self.mirror_pairs = mirror_pairs(d.landmark_names)

    def _rigid_on_anchor(self, point) -> bool:
        """On the anchor body, or on a child whose joints all turn about axes through the point
        (hip abduction points): such points move only with the root."""
        m = self.robot.model
        anchor = m.body(self.robot.description.anchor_body).id
        body = m.body(point.body).id
        if body == anchor:
            return True
        if m.body_parentid[body] != anchor:
            return False
        offset = np.asarray(point.offset)
        joints = range(m.body_jntadr[body], m.body_jntadr[body] + m.body_jntnum[body])
        return all(np.linalg.norm(np.cross(offset - m.jnt_pos[j], m.jnt_axis[j])) < 1e-9 for j in joints)

    # --- stage 1: root poses by PnP ------------------------------------------------------------
    def _initial_roots(self, keypoints: np.ndarray, confidence: np.ndarray, camera: Camera, fps: float) -> np.ndarray:
        """(T, 7): each frame's root pose by PnP from the frame before's (frame 0: standing), unless it moved faster
        than ``max_root_speed`` from the last pose kept. The loop keeps rotation matrices, and turns them into
        quaternions once for the clip: per-frame conversions were four fifths of its time, and they hold the GIL
        that packed clips' threads share."""
        k = camera.intrinsics()
        step = self.settings.max_root_speed / fps  # metres a frame
        rt = camera.extrinsics()
        r_cw, t_cw = rt[:, :3], rt[:, 3]
        stand = self.robot.default_state()
        position, r_wb = stand[:3].copy(), rot.np_apply(rot.to_matrix, stand[3:7])
        positions, matrices = np.tile(position, (len(keypoints), 1)), np.tile(r_wb, (len(keypoints), 1, 1))
        kept_at = 0
        for t in range(1, len(keypoints)):
            seen = confidence[t, self.rigid] >= self.settings.min_confidence
            if seen.sum() >= 4:
                # Initial guess: the previous frame's pose, in the camera frame.
                rvec, _ = cv2.Rodrigues(r_cw @ r_wb)
                tvec = (r_cw @ position + t_cw).reshape(3, 1)
                ok, rvec, tvec = cv2.solvePnP(
                    self.rigid_body[seen],
                    keypoints[t, self.rigid][seen].astype(np.float64),
                    k,
                    None,
                    rvec,
                    tvec,
                    useExtrinsicGuess=True,
                    flags=cv2.SOLVEPNP_ITERATIVE,
                )
                found = r_cw.T @ (tvec.ravel() - t_cw)
                if ok and np.linalg.norm(found - position) <= step * (t - kept_at):
                    r_cb, _ = cv2.Rodrigues(rvec)
                    r_wb, position, kept_at = r_cw.T @ r_cb, found, t
            positions[t], matrices[t] = position, r_wb
        quats = rot.np_apply(rot.from_matrix, matrices)
        quats[0] = stand[3:7]
        # Continuous orientations: each frame's sign follows the one before (no flip of q to -q).
        turns = np.where(np.einsum("ti,ti->t", quats[1:], quats[:-1]) < 0, -1.0, 1.0)
        quats[1:] *= np.cumprod(turns)[:, None]
        return np.concatenate([positions, quats], axis=1)

    # --- stage 2: everything at once -----------------------------------------------------------
    def fit(self, keypoints: np.ndarray, confidence: np.ndarray, camera: Camera, fps: float) -> FitResult:
        return self.fit_many([ClipLandmarks(keypoints, confidence, fps)], camera)[0]

    def fit_many(self, clips: Sequence[ClipLandmarks], camera: Camera) -> list[FitResult]:
        """Several clips filmed by one camera, fitted in one problem (padded to the longest): each clip's result
        is its own fit's, but every step's work is shared, which a GPU needs to be more than launch-bound."""
        s = self.settings
        dev = self.device
        lengths = [len(c.keypoints) for c in clips]
        frames = max(lengths)
        keypoints = [np.asarray(c.keypoints, dtype=np.float64) for c in clips]
        confidences = [np.asarray(c.confidence, dtype=np.float64) for c in clips]
        confidences = [np.where(c >= s.min_confidence, c, 0.0) for c in confidences]
        with ThreadPoolExecutor(min(len(clips), os.cpu_count() or 1)) as pool:  # OpenCV lets go of the GIL
            fps = [c.fps for c in clips]
            roots = list(pool.map(lambda k, c, f: self._initial_roots(k, c, camera, f), keypoints, confidences, fps))
        joints = self.robot.default_state()[7:]
        start = [np.concatenate([r, np.tile(joints, (len(r), 1))], axis=1) for r in roots]
        states = torch.as_tensor(_packed(start, frames, edge=True), device=dev)
        # Copies, since mirrored detections get swapped back in place; padding frames are unseen.
        target = torch.tensor(_packed(keypoints, frames, edge=True), device=dev)
        weight = torch.tensor(_packed(confidences, frames), device=dev)
        length = torch.as_tensor(lengths, device=dev)
        none_planted = torch.zeros(len(clips), frames, 4, dtype=torch.float64, device=dev)
        quadratic = torch.ones(len(clips), max(frames - 2, 0), dtype=torch.float64, device=dev)
        states = minimise(
            self._problem(camera, target, weight, none_planted, length, quadratic), states, s.iterations, s.tolerance
        )
        with torch.no_grad():
            pixels, _ = camera.project(self.fk.landmarks(states))
            swapped = self._unswap_mirrored(pixels, target, weight).tolist()
            feet = self.fk.feet(states).cpu().numpy()
        planted = [self._planted(f[:n], c.fps) for f, n, c in zip(feet, lengths, clips, strict=True)]
        planted_t = torch.as_tensor(_packed(planted, frames), dtype=torch.float64, device=dev)
        with torch.no_grad():
            accel = (states[:, 2:] - 2 * states[:, 1:-1] + states[:, :-2]).norm(dim=-1)
            huber = (s.smooth_huber / accel.clamp_min(1e-12)).clamp(max=1.0)  # IRLS weight of a Huber loss
        problem = self._problem(camera, target, weight, planted_t, length, huber)
        states = minimise(problem, states, s.contact_iterations, s.tolerance)
        with torch.no_grad():
            pixels, _ = camera.project(self.fk.landmarks(states))
            err = (pixels - target).norm(dim=-1)
            per_frame = ((err * weight).sum(-1) / weight.sum(-1).clamp_min(1e-9)).cpu().numpy()
        weights, fitted = weight.cpu().numpy(), states.cpu().numpy()
        return [
            self._result(fitted[b, :n], per_frame[b, :n], weights[b, :n], planted[b], swapped[b], clips[b].fps)
            for b, n in enumerate(lengths)
        ]

    def _planted(self, feet: np.ndarray, fps: float) -> np.ndarray:
        """(T, 4): feet low and slow enough to be standing on the floor."""
        s = self.settings
        speed = np.linalg.norm(np.gradient(feet[..., :2], axis=0), axis=-1) * fps
        return (feet[..., 2] - self.contact_z < s.contact_height) & (speed < s.contact_speed)

    def _result(self, frame_states: np.ndarray, per_frame: np.ndarray, confidence: np.ndarray, planted: np.ndarray,
                swapped: int, fps: float) -> FitResult:  # fmt: skip
        # A frame with fewer than 4 confident landmarks was not really seen: its error is unknown, not 0.
        unseen = (confidence > 0).sum(-1) < 4
        per_frame = np.where(unseen, np.inf, per_frame)
        frame_states = frame_states.copy()
        frame_states[:, 3:7] /= np.linalg.norm(frame_states[:, 3:7], axis=1, keepdims=True)
        frame_states[:, 7:] = np.clip(frame_states[:, 7:], self.robot.joint_limits[:, 0], self.robot.joint_limits[:, 1])
        motion = resample(Motion(frame_states, fps, name="fit"), self.settings.output_fps)
        return FitResult(
            motion,
            frame_states,
            per_frame,
            confidence,
            planted,
            stats={
                "mean_px": float(per_frame.mean()),
                "max_px": float(per_frame.max()),
                "planted_share": float(planted.mean()),
                "unseen_frames": int(unseen.sum()),
                "swapped_pairs": int(swapped),
            },
        )

    def _problem(self, camera: Camera, target: torch.Tensor, weight: torch.Tensor, planted: torch.Tensor,
                 length: torch.Tensor, accel_scale: torch.Tensor) -> Problem:  # fmt: skip
        """The objective of packed clips (B, T, …; clip b's frames from ``length[b]`` on are padding) as least
        squares: confidence-weighted robust reprojection (Huber), joint limits, the floor, feet found planted
        held at the stance height without sliding, and smooth accelerations of the root and joints, each triple
        of frames' weight scaled by ``accel_scale`` (B, T-2). Each weight is a share of a mean over the clip's own
        frames, so that a term means the same at any clip length."""
        s = self.settings
        frames = target.shape[1]
        real = torch.arange(frames, device=target.device) < length[:, None]  # (B, T)
        n = length.to(target.dtype)[:, None, None]
        lo = torch.as_tensor(self.robot.joint_limits[:, 0], device=target.device)
        hi = torch.as_tensor(self.robot.joint_limits[:, 1], device=target.device)
        data_share = weight / weight.sum((1, 2), keepdim=True).clamp_min(1e-9)
        limit, floor = (
            (2 * s.limit_weight / n) ** 0.5 * real[..., None],
            (2 * s.floor_weight / n) ** 0.5 * real[..., None],
        )
        height = (2 * s.contact_weight / planted.sum((1, 2), keepdim=True).clamp_min(1)) ** 0.5
        both = planted[:, 1:] * planted[:, :-1]
        slide = (20 * s.contact_weight / both.sum((1, 2), keepdim=True).clamp_min(1)) ** 0.5 * both.repeat_interleave(
            2, dim=-1
        )
        accel_weight = s.smooth_weight / (n[..., 0] - 2).clamp_min(1) * real[:, 2:] * accel_scale  # (B, T-2)

        def terms(states: torch.Tensor):
            poses = self.fk(states)  # one FK pass serves landmarks and feet
            pixels, _ = camera.project(self.fk.points(poses, self.fk.landmark_body, self.fk.landmark_offset))
            q = states[..., 7:]
            feet = self.fk.points(poses, self.fk.foot_body, self.fk.foot_offset)
            other = torch.cat(
                [
                    limit * (torch.relu(lo - q) - torch.relu(q - hi)),
                    floor * torch.relu(self.contact_z - feet[..., 2]),
                    height * (feet[..., 2] - self.contact_z) * planted,
                ],
                dim=-1,
            )
            return pixels - target, other, feet[..., :2].flatten(-2)

        def robust(diff: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            err = diff.norm(dim=-1)
            loss = torch.where(err < s.huber_px, 0.5 * err**2, s.huber_px * (err - 0.5 * s.huber_px))
            reweight = torch.where(err < s.huber_px, 1.0, s.huber_px / err.clamp_min(1e-12))  # IRLS
            return loss, reweight

        def frame(states: torch.Tensor):
            diff, other, feet = terms(states)
            return torch.cat([diff.flatten(-2), other], dim=-1), feet

        def reweight(residuals: torch.Tensor) -> torch.Tensor:
            diff = residuals[..., : 2 * target.shape[2]].unflatten(-1, (-1, 2))
            data = (robust(diff)[1] * data_share).sqrt().repeat_interleave(2, dim=-1)
            return torch.cat([data, torch.ones_like(residuals[..., data.shape[-1] :])], dim=-1)

        def cost(states: torch.Tensor) -> torch.Tensor:
            diff, other, feet = terms(states)
            accel = states[:, 2:] - 2 * states[:, 1:-1] + states[:, :-2]
            return (
                (robust(diff)[0] * data_share).sum((1, 2))
                + 0.5 * (other**2).sum((1, 2))
                + 0.5 * ((slide * (feet[:, 1:] - feet[:, :-1])) ** 2).sum((1, 2))
                + (accel_weight[..., None] * accel**2).sum((1, 2))
            )

        free = real.clone()
        free[:, 0] = False  # frame 0 is anchored to the standing pose
        return Problem(frame, reweight, slide, 2 * accel_weight, cost, free)

    def _unswap_mirrored(self, pixels: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        """Swap back, in place, the (clip, frame, left/right pair) detections that the fitted ``pixels``
        explain far better swapped; a landmark's confidence goes with it. Returns how many in each clip (B,)."""
        if not self.mirror_pairs:
            return torch.zeros(len(target), dtype=torch.long)
        s = self.settings
        a, b = (torch.as_tensor(i, device=target.device) for i in zip(*self.mirror_pairs, strict=True))
        ka, kb, wa, wb = target[..., a, :], target[..., b, :], weight[..., a], weight[..., b]
        pa, pb = pixels[..., a, :], pixels[..., b, :]
        keep = wa * (pa - ka).norm(dim=-1) + wb * (pb - kb).norm(dim=-1)
        cross = wb * (pa - kb).norm(dim=-1) + wa * (pb - ka).norm(dim=-1)
        swap = (cross < s.swap_ratio * keep) & (keep > s.swap_min_px * (wa + wb))  # (B, T, pairs)
        target[..., a, :] = torch.where(swap[..., None], kb, ka)
        target[..., b, :] = torch.where(swap[..., None], ka, kb)
        weight[..., a], weight[..., b] = torch.where(swap, wb, wa), torch.where(swap, wa, wb)
        return swap.sum((1, 2)).cpu()


def _packed(arrays: Sequence[np.ndarray], frames: int, edge: bool = False) -> np.ndarray:
    """Per-clip arrays (T_b, …) stacked as (B, frames, …): padded with each clip's last frame, or with zeros."""
    pad = lambda a: ((0, frames - len(a)),) + ((0, 0),) * (a.ndim - 1)  # noqa: E731
    return np.stack([np.pad(a, pad(a), mode="edge" if edge else "constant") for a in arrays])
