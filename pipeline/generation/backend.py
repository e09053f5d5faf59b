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

from pipeline.generation.choreography import Choreographer, Choreography
from pipeline.generation.defects import (
    PHYSICS_DEFECTS,
    PROMPT_DEFECTS,
    VIDEO_DEFECTS,
    DefectNotApplicable,
    Film,
    defect_rng,
    defective_film,
    defective_motion,
    defective_program,
)
from pipeline.generation.render import SceneRenderer
from pipeline.generation.video_io import VideoMeta, write_mp4
from pipeline.motion import Motion
from pipeline.motion.formats.native import write_native
from pipeline.motion.resample import resample
from pipeline.prompts.proposal import Proposal, ProposalError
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
        self._choreographies: dict[tuple, Choreography] = {}

    def _choreography(self, proposal: Proposal, seed: int):
        """The same program and seed are choreographed once: a clip filmed clean and with video defects shares
        its motion (choreography is the slow part of filming a short clip)."""
        key = (proposal.behaviours, proposal.text, seed)
        if key not in self._choreographies:
            if len(self._choreographies) >= 8:
                self._choreographies.pop(next(iter(self._choreographies)))
            self._choreographies[key] = self.choreographer(proposal, seed=seed)
        return self._choreographies[key]

    def generate(
        self,
        proposal: Proposal,
        reference: np.ndarray | None,
        camera: Camera,
        seed: int,
        out_dir: Path,
        progress=None,
        defect: str | None = None,
        strict: bool = False,
    ) -> GeneratedVideo:
        """``defect`` (a name of ``pipeline.generation.defects.DEFECTS``) films the prompt with that defect; one
        that cannot apply to this prompt (another side for a call without one) leaves the clip clean, or with
        ``strict`` raises DefectNotApplicable before anything is rendered. The metadata's ``extra.defect`` says
        which was applied."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        rng, asked = defect_rng(seed), defect
        filmed = proposal
        if defect in PROMPT_DEFECTS:
            try:
                program = proposal.program()
            except ProposalError:
                program = ()  # nothing to change: the choreographer says why it cannot play the prompt
            changed = defective_program(defect, program, rng) if program else None
            filmed = proposal if changed is None else Proposal.of(changed)
            defect = None if changed is None else defect
        choreography = self._choreography(filmed, seed)
        motion = choreography.motion
        if defect in PHYSICS_DEFECTS:
            changed = defective_motion(defect, self.robot, motion, rng)
            motion = motion if changed is None else changed
            defect = None if changed is None else defect
        shown = resample(motion, self.fps)
        if strict and asked != defect:
            raise DefectNotApplicable(f"{asked} cannot be filmed for {proposal.text!r}")
        effects = None
        if defect in VIDEO_DEFECTS:
            effects = defective_film(defect, self.robot, shown.num_frames, shown.fps, camera, rng)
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
            extra={
                "duration_s": shown.duration,
                "amplitude_scales": choreography.motion.meta["amplitude_scales"],
                **({"defect": defect} if defect else {}),
            },
            progress=progress,
            effects=effects,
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
    effects: Film | None = None,
) -> GeneratedVideo:
    """Render a motion (one frame per state, at its own rate) into ``video.mp4`` + ``video.json`` and
    keep it as ``truth.npz``: a clip whose truth is known. ``effects`` films it with a video defect; the truth
    is then what the frames show."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    effects = effects or Film(motion.num_frames, motion.fps)
    states = motion.states if effects.states is None else effects.states(motion.states)
    if effects.order is not None:
        states = states[effects.order]
    motion = motion.with_states(states)
    with SceneRenderer(robot, camera, private=effects.private_model) as renderer:

        def frames():
            for i, state in enumerate(motion.states):
                if progress is not None:
                    progress(i + 1, motion.num_frames)
                for edit in effects.model_edits:
                    edit(i, renderer.model)
                image = renderer.render(state)
                for change in effects.image_edits:
                    image = change(i, image)
                yield image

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
