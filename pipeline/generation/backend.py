"""Video generators behind one interface; ``sim`` is the embedded one (choreographer + MuJoCo renderer).

``generate(proposal, reference, camera, seed, out_dir)`` writes ``video.mp4``, ``video.json`` (VideoMeta)
and, when the generator knows it, ``truth.npz``: the trajectory shown, one state per video frame.
The Wan2.2 backend implements the same interface (its own issue).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from pipeline.generation.choreography import Choreographer
from pipeline.generation.render import SceneRenderer
from pipeline.generation.video_io import VideoMeta, write_mp4
from pipeline.motion import Motion
from pipeline.motion.formats.native import write_native
from pipeline.motion.resample import resample
from pipeline.prompts.proposal import Proposal
from pipeline.robot.camera import Camera
from pipeline.robot.model import Robot

VIDEO_FPS = 24.0


@dataclass(frozen=True)
class GeneratedVideo:
    video: Path
    meta: VideoMeta
    meta_path: Path
    truth: Path | None


class VideoGenerator(Protocol):
    name: str

    def generate(
        self, proposal: Proposal, reference: np.ndarray, camera: Camera, seed: int, out_dir: Path
    ) -> GeneratedVideo: ...


def canonical_reference(robot: Robot, camera: Camera | None = None) -> np.ndarray:
    """The reference image: the default standing pose from the camera (frame 0 of every video)."""
    with SceneRenderer(robot, camera) as renderer:
        return renderer.render(robot.default_state())


def prompt_record(proposal: Proposal) -> dict[str, object]:
    return {
        "text": proposal.text,
        "generation_prompt": proposal.generation_prompt,
        "description": proposal.description,
        "instruction": proposal.instruction,
        "behaviours": proposal.details()["behaviours"],
    }


class SimGenerator:
    """Plays the prompt's behaviour program on the robot and films it: a video whose truth we know."""

    name = "sim"

    def __init__(self, robot: Robot, fps: float = VIDEO_FPS):
        self.robot = robot
        self.fps = fps
        self.choreographer = Choreographer(robot)

    def generate(
        self, proposal: Proposal, reference: np.ndarray | None, camera: Camera, seed: int, out_dir: Path, progress=None
    ) -> GeneratedVideo:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        choreography = self.choreographer(proposal, seed=seed)
        shown = resample(choreography.motion, self.fps)
        if reference is None:
            reference = canonical_reference(self.robot, camera)
        cv2.imwrite(str(out_dir / "reference.png"), reference[:, :, ::-1])
        return film(
            self.robot,
            shown.with_meta(seed=seed),
            camera,
            out_dir,
            prompt=prompt_record(proposal),
            seed=seed,
            generator=self.name,
            extra={"duration_s": shown.duration, "amplitude_scales": choreography.motion.meta["amplitude_scales"]},
            progress=progress,
        )


def film(
    robot: Robot,
    motion: Motion,
    camera: Camera,
    out_dir: Path,
    prompt: dict[str, object] | None = None,
    seed: int = 0,
    generator: str = "render",
    extra: dict[str, object] | None = None,
    progress=None,
) -> GeneratedVideo:
    """Render a motion (one frame per state, at its own rate) into ``video.mp4`` + ``video.json`` and
    keep it as ``truth.npz``: a clip whose truth is known."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with SceneRenderer(robot, camera) as renderer:

        def frames():
            for i, state in enumerate(motion.states):
                if progress is not None:
                    progress(i + 1, motion.num_frames)
                yield renderer.render(state)

        count = write_mp4(frames(), out_dir / "video.mp4", motion.fps)
    truth = out_dir / "truth.npz"
    write_native(motion, truth, robot.description.joints)
    meta = VideoMeta.filmed(
        camera,
        motion.fps,
        count,
        seed=seed,
        prompt=prompt or {"text": motion.name},
        generator=generator,
        robot=robot.description.name,
        extra=extra or {},
    )
    return GeneratedVideo(out_dir / "video.mp4", meta, meta.write(out_dir / "video.json"), truth)
