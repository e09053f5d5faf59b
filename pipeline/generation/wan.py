"""The Wan2.2 image-to-video backend: the fine-tuned video model behind the same interface as ``sim``.

diffusers' ``WanImageToVideoPipeline`` from a local Wan2.2-I2V-A14B directory (diffusers layout: the
high-noise ``transformer``, the low-noise ``transformer_2``, the VAE, UMT5 and the scheduler), with the
robot LoRA on the low-noise expert. Each video starts from the canonical reference image (the robot
standing, seen from the fixed camera) and follows the structured generation prompt; the camera in its
metadata is the one that reference was rendered with, so extraction projects through the right model.
Loading is lazy: a GPU actor builds its pipeline on the first clip and keeps it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import torch
from pydantic import ConfigDict

from pipeline.devices import check_device, resolve_device
from pipeline.generation.backend import GeneratedVideo, canonical_reference, prompt_record
from pipeline.generation.video_io import VideoMeta, write_mp4
from pipeline.prompts.proposal import Proposal
from pipeline.robot.camera import Camera
from pipeline.robot.model import Robot

NEGATIVE_PROMPT = (
    "camera motion, zoom, cut, blurry, distorted robot, extra legs, missing legs, melting, morphing, "
    "changing colour, text, watermark, low quality"
)


@dataclass(frozen=True)
class WanSettings:
    """A batch's Wan2.2 settings. Weights are named, never given as paths: ``model`` and ``lora`` are names
    the deployment registers (``UNIMO_MODELS``), so a client can neither read nor load a file of its choice.

    The clip defaults are the paper's: 832×480 at 24 fps, 241 frames (10 s; frame counts are 4k + 1 for the
    VAE's temporal stride). Wan2.2-I2V-A14B was trained on 81 frames at 16 fps: longer clips work but cost
    memory and time roughly in proportion to the frame count, and drift more; ``num_frames`` sets the length.
    """

    __pydantic_config__ = ConfigDict(extra="forbid")

    model: str = "wan22"  # registered Wan2.2-I2V-A14B directory (diffusers layout)
    lora: str | None = None  # registered LoRA from ``unimo finetune wan22``
    width: int = 832
    height: int = 480
    num_frames: int = 241
    fps: float = 24.0
    steps: int = 40
    guidance: float = 3.5
    guidance_low_noise: float = 3.5
    max_sequence_length: int = 512
    device: str = "auto"
    dtype: Literal["bfloat16", "float16", "float32"] = "bfloat16"

    def __post_init__(self) -> None:
        if self.num_frames < 5 or (self.num_frames - 1) % 4:
            raise ValueError(f"num_frames must be 4k + 1 (Wan's VAE), got {self.num_frames}")
        if self.width % 16 or self.height % 16 or min(self.width, self.height) < 16:
            raise ValueError(f"width and height must be multiples of 16, got {self.width}×{self.height}")
        if self.fps <= 0 or self.steps < 1:
            raise ValueError("fps must be positive and steps ≥ 1")
        check_device(self.device)


def torch_dtype(name: str) -> torch.dtype:
    try:
        return {"bfloat16": torch.bfloat16, "float16": torch.float16, "float32": torch.float32}[name]
    except KeyError:
        raise ValueError(f"dtype must be bfloat16, float16 or float32, got {name!r}") from None


def load_wan_pipeline(weights: str | Path, dtype: torch.dtype, low_noise_only: bool = False):
    """The I2V pipeline from a local directory. ``low_noise_only`` skips the high-noise expert (training
    touches only ``transformer_2``)."""
    from diffusers import WanImageToVideoPipeline

    if not (Path(weights) / "model_index.json").is_file():
        raise FileNotFoundError(f"no Wan2.2 weights at {weights} (a local diffusers directory; nothing is downloaded)")
    extra = {"transformer": None} if low_noise_only else {}
    return WanImageToVideoPipeline.from_pretrained(str(weights), dtype=dtype, local_files_only=True, **extra)


def load_robot_lora(pipe, lora: str | Path) -> None:
    """The LoRA trained by ``unimo finetune wan22``, into the low-noise expert."""
    path = Path(lora)
    if not path.exists():
        raise FileNotFoundError(f"no LoRA weights at {lora}")
    if path.is_dir():
        pipe.load_lora_weights(str(path), adapter_name="robot", load_into_transformer_2=True)
    else:
        pipe.load_lora_weights(
            str(path.parent), weight_name=path.name, adapter_name="robot", load_into_transformer_2=True
        )


class WanGenerator:
    """Wan2.2 with the settings of a batch; ``weights`` and ``lora`` are the local paths the deployment
    registers under the settings' names."""

    name = "wan22"

    def __init__(self, robot: Robot, settings: WanSettings, weights: str | Path, lora: str | Path | None = None):
        self.robot = robot
        self.settings = settings
        self.weights, self.lora = Path(weights), (Path(lora) if lora is not None else None)
        self._pipe = None

    @property
    def device(self) -> str:
        return resolve_device(self.settings.device)

    def pipe(self):
        if self._pipe is None:
            pipe = load_wan_pipeline(self.weights, torch_dtype(self.settings.dtype))
            if self.lora is not None:
                load_robot_lora(pipe, self.lora)
            pipe.set_progress_bar_config(disable=True)
            self._pipe = pipe.to(self.device)
        return self._pipe

    def camera_for(self, camera: Camera) -> Camera:
        """The given view at the model's output size (same vertical field of view)."""
        return replace(camera, width=self.settings.width, height=self.settings.height)

    def generate(
        self, proposal: Proposal, reference: np.ndarray | None, camera: Camera, seed: int, out_dir: Path, progress=None
    ) -> GeneratedVideo:
        from PIL import Image

        s = self.settings
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        camera = self.camera_for(camera)
        if reference is None:
            reference = canonical_reference(self.robot, camera)
        if reference.shape[:2] != (s.height, s.width):
            reference = cv2.resize(reference, (s.width, s.height), interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(out_dir / "reference.png"), reference[:, :, ::-1])

        def step_end(pipe, i, t, kwargs):
            if progress is not None:
                progress(i + 1, s.steps)
            return kwargs

        pipe = self.pipe()
        frames = pipe(
            image=Image.fromarray(reference),
            prompt=proposal.generation_prompt,
            negative_prompt=NEGATIVE_PROMPT,
            height=s.height,
            width=s.width,
            num_frames=s.num_frames,
            num_inference_steps=s.steps,
            guidance_scale=s.guidance,
            guidance_scale_2=s.guidance_low_noise if pipe.config.boundary_ratio is not None else None,
            max_sequence_length=s.max_sequence_length,
            generator=torch.Generator(device="cpu").manual_seed(seed),
            output_type="np",
            callback_on_step_end=step_end,
        ).frames[0]
        video = (np.clip(frames, 0.0, 1.0) * 255).round().astype(np.uint8)
        count = write_mp4(video, out_dir / "video.mp4", s.fps)
        meta = VideoMeta.filmed(
            camera,
            s.fps,
            count,
            seed=seed,
            prompt=prompt_record(proposal),
            generator=self.name,
            robot=self.robot.description.name,
            extra={"model": s.model, "lora": s.lora, "steps": s.steps, "guidance": s.guidance},
        )
        return GeneratedVideo(out_dir / "video.mp4", meta, meta.write(out_dir / "video.json"), None)
