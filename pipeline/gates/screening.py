"""Screening, before extraction: is this clip worth lifting to 3D at all?

Built-in checks that need no model (the embedded default), all from the fixed camera's background
plate (the robot's scene rendered without the robot under the clip's camera):

- the clip matches its metadata (resolution, fps, frame count; see ``read_clip``);
- the robot is present in every frame and wholly inside it (its silhouette never touches the edge);
- its appearance stays that of frame 0 (colour statistics of the silhouette) and its size stays plausible;
- the camera and the background stay fixed (no global shift, no change outside the silhouette);
- there is motion at all (the silhouette changes);
- the picture never stalls and then jumps: a run of repeated frames inside the motion whose end changes the
  picture more than the motion on either side of it (a video model's frozen frames; a natural hold eases in and
  out; the still frames a clip opens on are the robot standing before it sets off, however briskly).

A VLM judge (``pipeline.gates.vlm_judge``) can be added after them; a clip passes when every screener does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
from pydantic import ConfigDict

from pipeline.gates.decision import GateDecision
from pipeline.generation.render import SceneRenderer
from pipeline.generation.video_io import VideoError, VideoMeta, read_clip
from pipeline.robot.model import Robot


@dataclass(frozen=True)
class Clip:
    frames: np.ndarray  # (T, H, W, 3) uint8 RGB
    meta: VideoMeta
    background: np.ndarray  # (H, W, 3) uint8: the scene without the robot, same camera


def load_clip(robot: Robot, video: str | Path, meta_path: str | Path) -> Clip:
    """The clip, checked against its metadata, with its camera's background plate; VideoError if unusable."""
    meta = VideoMeta.read(meta_path)
    if meta.robot != robot.description.name:
        raise VideoError(f"{video}: a video of {meta.robot!r}, not {robot.description.name!r}")
    frames = read_clip(video, meta)
    with SceneRenderer(robot, meta.camera_model()) as renderer:
        background = renderer.background()
    return Clip(frames, meta, background)


class Screener(Protocol):
    name: str

    def screen(self, clip: Clip) -> GateDecision: ...


@dataclass(frozen=True)
class ScreenSettings:
    """The built-in checks' limits."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    foreground_level: int = 28  # per-channel difference from the plate that counts as robot
    min_area_share: float = 0.35  # of frame 0's silhouette area: below, the robot is missing
    max_area_share: float = 2.5  # above: something else has appeared or the robot has grown
    edge_band_px: int = 2  # robot pixels this close to the border: the robot is cut off
    edge_level: int = 75  # ... counting only strong differences: the floor's mirror image is dimmer than the robot
    max_chroma_distance: float = 0.35  # Bhattacharyya distance of a*b* histograms to frame 0
    max_lightness_change: float = 45.0  # mean L* (0-255 scale) change of the silhouette to frame 0
    max_camera_shift_px: float = 1.0  # global translation of the background to frame 0
    max_background_change: float = 6.0  # mean absolute difference outside the silhouettes, grey levels
    min_motion_share: float = 0.04  # largest silhouette change to frame 0, share of its area
    # A stall: frames that change the picture by less than stall_level (mean grey levels) for at least
    # min_stall_s, then a frame that changes it by more than stall_jump_level and stall_jump_ratio × the change
    # just before the run and just after the jump. Measured on 20 quick-preset clips with and without
    # frozen_frames (bench/README.md): held pictures jump 1.5–4.7× the motion around them, natural holds 0.4× at most.
    stall_level: float = 0.1
    min_stall_s: float = 0.25
    stall_jump_level: float = 1.0
    stall_jump_ratio: float = 1.2
    frame_stride: int = 2  # every n-th frame is checked (and always the last)


@dataclass(frozen=True)
class VLMJudgeSettings:
    """The VLM judge, by the name of a chat endpoint the deployment configures (``UNIMO_ENDPOINTS``): a batch
    never carries a URL or a key."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    endpoint: str
    min_score: float = 6.0  # every criterion (1–10) must reach it
    frames: int = 8  # sampled evenly through the clip

    def __post_init__(self) -> None:
        if not 1 <= self.min_score <= 10 or self.frames < 1:
            raise ValueError("min_score must be in [1, 10] and frames ≥ 1")


@dataclass(frozen=True)
class ScreeningSettings:
    """The screening stage's settings for a batch: the built-in checks, then optionally the VLM judge."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    checks: ScreenSettings = field(default_factory=ScreenSettings)
    vlm: VLMJudgeSettings | None = None


class BuiltinScreener:
    name = "builtin"

    def __init__(self, settings: ScreenSettings | None = None):
        self.settings = settings or ScreenSettings()

    def silhouette(self, frame: np.ndarray, background: np.ndarray, level: int | None = None) -> np.ndarray:
        diff = np.abs(frame.astype(np.int16) - background.astype(np.int16)).max(axis=-1)
        mask = (diff > (level or self.settings.foreground_level)).astype(np.uint8)
        return cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)).astype(bool)  # codec speckle out

    def screen(self, clip: Clip) -> GateDecision:
        s = self.settings
        frames = clip.frames
        if frames.shape[1:] != clip.background.shape:
            return GateDecision(False, {}, f"background plate {clip.background.shape} ≠ frames {frames.shape[1:]}")
        picked = sorted({*range(0, len(frames), s.frame_stride), len(frames) - 1})
        masks = np.stack([self.silhouette(frames[t], clip.background) for t in picked])
        cores = np.stack([self.silhouette(frames[t], clip.background, s.edge_level) for t in picked])
        area0 = float(masks[0].sum())
        if area0 < 50:
            return GateDecision(False, {"area_px": area0}, "no robot in frame 0 (it must show the robot standing)")
        checks = [
            self._present(picked, masks, area0),
            self._inside(picked, cores),
            self._appearance(picked, frames, masks),
            self._fixed_camera(picked, frames, masks),
            self._motion(masks, area0),
            self._continuity(frames, clip.meta.fps),
        ]
        return GateDecision.combine(checks)

    def _present(self, picked: list[int], masks: np.ndarray, area0: float) -> GateDecision:
        share = masks.reshape(len(masks), -1).sum(1) / area0
        low, high = share < self.settings.min_area_share, share > self.settings.max_area_share
        scores = {"min_area_share": float(share.min()), "max_area_share": float(share.max())}
        if low.any():
            return GateDecision(
                False, scores, f"robot missing in {low.sum()} checked frames (first at frame {_first(picked, low)})"
            )
        if high.any():
            return GateDecision(
                False,
                scores,
                f"robot silhouette grows to {share.max():.1f}× frame 0 (first at frame {_first(picked, high)})",
            )
        return GateDecision(True, scores)

    def _inside(self, picked: list[int], masks: np.ndarray) -> GateDecision:
        b = self.settings.edge_band_px
        # Top, left and right: the floor's mirror image of the robot reaches the bottom edge in good clips,
        # so a robot leaving at the bottom (walking at the camera) is caught by its growing silhouette instead.
        edge = np.zeros(masks.shape[1:], bool)
        edge[:b], edge[:, :b], edge[:, -b:] = True, True, True
        touching = (masks & edge).reshape(len(masks), -1).any(1)
        scores = {"edge_frames": float(touching.sum())}
        if touching.any():
            return GateDecision(
                False,
                scores,
                f"robot cut off at the frame edge in {touching.sum()} checked frames "
                f"(first at frame {_first(picked, touching)})",
            )
        return GateDecision(True, scores)

    def _appearance(self, picked: list[int], frames: np.ndarray, masks: np.ndarray) -> GateDecision:
        def stats(t: int, mask: np.ndarray) -> tuple[np.ndarray, float]:
            lab = cv2.cvtColor(frames[t], cv2.COLOR_RGB2LAB)
            m = mask.astype(np.uint8)
            hist = cv2.calcHist([lab], [1, 2], m, [16, 16], [0, 256, 0, 256])
            return cv2.normalize(hist, hist, 1.0, 0.0, cv2.NORM_L1), float(lab[..., 0][mask].mean())

        hist0, light0 = stats(picked[0], masks[0])
        chroma, light = [], []
        for t, mask in zip(picked, masks, strict=True):
            if mask.sum() < 50:
                chroma.append(0.0)
                light.append(0.0)
                continue
            hist, lightness = stats(t, mask)
            chroma.append(cv2.compareHist(hist0, hist, cv2.HISTCMP_BHATTACHARYYA))
            light.append(abs(lightness - light0))
        chroma_a, light_a = np.array(chroma), np.array(light)
        scores = {"max_chroma_distance": float(chroma_a.max()), "max_lightness_change": float(light_a.max())}
        bad = (chroma_a > self.settings.max_chroma_distance) | (light_a > self.settings.max_lightness_change)
        if bad.any():
            return GateDecision(
                False,
                scores,
                f"robot appearance changes from frame {_first(picked, bad)} (colour distance {chroma_a.max():.2f}, "
                f"lightness change {light_a.max():.0f})",
            )
        return GateDecision(True, scores)

    def _fixed_camera(self, picked: list[int], frames: np.ndarray, masks: np.ndarray) -> GateDecision:
        kernel = np.ones((15, 15), np.uint8)
        grey0 = cv2.cvtColor(frames[picked[0]], cv2.COLOR_RGB2GRAY).astype(np.float32)
        window = cv2.createHanningWindow(grey0.shape[::-1], cv2.CV_32F)
        shifts, changes = [], []
        for t, mask in zip(picked, masks, strict=True):
            # A moved camera makes the whole frame differ from the plate: then only frame 0's robot is masked.
            both = mask | masks[0] if mask.mean() < 0.3 else masks[0]
            robot = cv2.dilate(both.astype(np.uint8), kernel).astype(bool)
            grey = cv2.cvtColor(frames[t], cv2.COLOR_RGB2GRAY).astype(np.float32)
            changes.append(float(np.abs(grey - grey0)[~robot].mean()))
            # The robot's own motion would pull the estimate: blank it out on both sides.
            fill = float(grey0.mean())
            (dx, dy), _ = cv2.phaseCorrelate(np.where(robot, fill, grey0), np.where(robot, fill, grey), window)
            shifts.append(float(np.hypot(dx, dy)))
        shift_a, change_a = np.array(shifts), np.array(changes)
        scores = {"max_camera_shift_px": float(shift_a.max()), "max_background_change": float(change_a.max())}
        bad = (shift_a > self.settings.max_camera_shift_px) | (change_a > self.settings.max_background_change)
        if bad.any():
            return GateDecision(
                False,
                scores,
                f"camera or background moves from frame {_first(picked, bad)} (shift {shift_a.max():.1f} px, "
                f"background change {change_a.max():.1f} levels)",
            )
        return GateDecision(True, scores)

    def _motion(self, masks: np.ndarray, area0: float) -> GateDecision:
        change = float((masks ^ masks[0]).reshape(len(masks), -1).sum(1).max() / area0)
        scores = {"max_motion_share": change}
        if change < self.settings.min_motion_share:
            return GateDecision(False, scores, f"no motion: the silhouette changes by at most {100 * change:.1f} %")
        return GateDecision(True, scores)

    def _continuity(self, frames: np.ndarray, fps: float) -> GateDecision:
        s = self.settings
        # Every frame, not every frame_stride-th: a stall is a run of consecutive frames. change[t]: frame t → t+1,
        # so a run change[start:t] below the level shows frames start..t as one picture, and frame t+1 jumps.
        change = np.array([cv2.absdiff(frames[t], frames[t - 1]).mean() for t in range(1, len(frames))])
        worst, where = 0.0, (0, 0)
        t = 0
        while t < len(change):
            if change[t] >= s.stall_level:
                t += 1
                continue
            start = t
            while t < len(change) and change[t] < s.stall_level:
                t += 1
            if t - start < s.min_stall_s * fps or t == len(change) or start == 0:
                # Too short; or held to the clip's end; or the clip opens on it: a freeze interrupts motion, and
                # before the first change there is none, only the robot standing (a trot that sets off at once
                # jumps 2× the median of its alternating steps, bench/README.md, "A brisk start is no stall").
                continue
            before, after = change[max(0, start - 3) : start], change[t + 1 : t + 5]
            if not len(after) or np.median(after) < s.stall_level:
                # Not a jump into motion: a still pose held to the clip's end, where the encoder's last frame
                # differs, or one changed frame inside a hold. A frozen video jumps ahead into a robot that moves.
                continue
            around = max(before.mean() if len(before) else 0.0, np.median(after))
            ratio = change[t] / max(float(around), 1e-3)
            if change[t] > s.stall_jump_level and ratio > worst:
                worst, where = float(ratio), (start, t)
        scores = {"max_stall_jump_ratio": worst}
        if worst > s.stall_jump_ratio:
            start, end = where
            return GateDecision(
                False,
                scores,
                f"the picture stalls for {(end - start + 1) / fps:.1f} s (frames {start}–{end}), then jumps "
                f"{worst:.1f}× the motion around it: frozen frames",
            )
        return GateDecision(True, scores)


def _first(picked: list[int], flags: np.ndarray) -> int:
    return picked[int(np.argmax(flags))]


def screen(clip: Clip, screeners: list[Screener]) -> GateDecision:
    """Every screener in order; a failure ends the screening (a costly judge never sees a broken clip)."""
    decisions = []
    for screener in screeners:
        decisions.append(screener.screen(clip))
        if not decisions[-1].passed:
            break
    return GateDecision.combine(decisions)


def screen_video(robot: Robot, video: str | Path, meta_path: str | Path, screeners: list[Screener]) -> GateDecision:
    """Screen a clip on disk: an unreadable, truncated or mislabelled file is a rejection with its reason."""
    try:
        clip = load_clip(robot, video, meta_path)
    except VideoError as exc:
        return GateDecision(False, {}, str(exc))
    return screen(clip, screeners)
