"""Video files: H.264 mp4 (yuv420p, plays in browsers and common players) and their metadata.

Every generated video sits beside a ``.json`` with what later stages need and a reader can check:
fps, resolution, frame count, the camera (intrinsics and extrinsics), seed, prompt texts, generator.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import imageio_ffmpeg
import numpy as np

from pipeline.robot.camera import Camera


class VideoError(ValueError):
    """A video or its metadata is missing, unreadable or inconsistent."""


@dataclass(frozen=True)
class VideoMeta:
    fps: float
    width: int
    height: int
    num_frames: int
    camera: dict[str, Any]
    seed: int
    prompt: dict[str, Any]  # text, generation_prompt, description, instruction
    generator: str
    robot: str
    extra: dict[str, Any] = field(default_factory=dict)

    @staticmethod
    def filmed(camera: Camera, fps: float, num_frames: int, **rest: Any) -> VideoMeta:
        """The metadata of a clip filmed by ``camera``: its resolution and model come from the camera."""
        return VideoMeta(fps=fps, width=camera.width, height=camera.height, num_frames=num_frames,
                         camera=camera.to_dict(), **rest)  # fmt: skip

    def camera_model(self) -> Camera:
        return Camera.from_dict(self.camera)

    @staticmethod
    def of_video(path: str | Path, camera: Camera, robot: str, prompt: str = "") -> VideoMeta:
        """The metadata of a clip we did not make, read from the file (every frame decoded)."""
        return VideoMeta.external(probe_video(path), camera, robot, prompt, str(path))

    @staticmethod
    def external(probe: VideoProbe, camera: Camera, robot: str, prompt: str, source: str) -> VideoMeta:
        """A clip we did not make: its own resolution, fps and frame count, filmed by ``camera`` (its pose and
        vertical field of view, at the video's resolution)."""
        at_size = Camera(probe.width, probe.height, camera.fovy, camera.position, camera.rotation)
        return VideoMeta.filmed(at_size, probe.fps, probe.num_frames, seed=0, prompt={"text": prompt},
                                generator="external", robot=robot, extra={"source": source})  # fmt: skip

    def write(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(asdict(self), indent=2, sort_keys=True))
        return path

    @staticmethod
    def read(path: str | Path) -> VideoMeta:
        try:
            data = json.loads(Path(path).read_text())
            meta = VideoMeta(**data)
        except (OSError, json.JSONDecodeError, TypeError) as exc:
            raise VideoError(f"{path}: unreadable video metadata: {exc}") from exc
        if meta.fps <= 0 or meta.width <= 0 or meta.height <= 0 or meta.num_frames <= 0:
            raise VideoError(f"{path}: fps, resolution and frame count must be positive")
        camera = meta.camera_model()
        if (camera.width, camera.height) != (meta.width, meta.height):
            raise VideoError(
                f"{path}: camera resolution {camera.width}×{camera.height} ≠ video {meta.width}×{meta.height}"
            )
        return meta


def write_mp4(frames: Iterable[np.ndarray], path: str | Path, fps: float, quality_crf: int = 18) -> int:
    """Encode RGB frames (H, W, 3 uint8); returns the number written. Width and height must be even."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = None
    count = 0
    try:
        for frame in frames:
            if writer is None:
                h, w = frame.shape[:2]
                if h % 2 or w % 2:
                    raise VideoError(f"frame size {w}×{h} must be even for H.264")
                writer = imageio_ffmpeg.write_frames(
                    str(path),
                    (w, h),
                    fps=fps,
                    codec="libx264",
                    pix_fmt_out="yuv420p",
                    macro_block_size=2,
                    output_params=["-crf", str(quality_crf), "-preset", "veryfast", "-movflags", "+faststart"],
                    ffmpeg_log_level="error",
                )
                writer.send(None)
            writer.send(np.ascontiguousarray(frame, dtype=np.uint8))
            count += 1
    finally:
        if writer is not None:
            writer.close()
    if count == 0:
        raise VideoError("no frames to write")
    return count


def _decode(path: str | Path) -> tuple[dict[str, Any], Iterator[np.ndarray]]:
    """The stream's header and its frames (H, W, 3) uint8 RGB one at a time; clear errors for missing or broken
    files, raised as the frames are read."""
    path = Path(path)
    if not path.is_file():
        raise VideoError(f"{path}: no such video")
    try:
        reader = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
        info = next(reader)
        w, h = info["size"]
    except (RuntimeError, OSError, StopIteration, KeyError) as exc:
        raise VideoError(f"{path}: unreadable video: {exc}") from exc

    def frames() -> Iterator[np.ndarray]:
        try:
            for buf in reader:
                yield np.frombuffer(buf, dtype=np.uint8).reshape(h, w, 3)
        except (RuntimeError, OSError) as exc:
            raise VideoError(f"{path}: unreadable video: {exc}") from exc

    return info, frames()


def read_video(path: str | Path) -> tuple[np.ndarray, float]:
    """All frames (T, H, W, 3) uint8 RGB and the fps; clear errors for missing or broken files."""
    info, decoded = _decode(path)
    frames = list(decoded)
    if not frames:
        raise VideoError(f"{path}: the video has no frames")
    return np.stack(frames), float(info["fps"])


@dataclass(frozen=True)
class VideoProbe:
    width: int
    height: int
    fps: float
    num_frames: int


def probe_video(path: str | Path) -> VideoProbe:
    """What a clip is, found by decoding all of it frame by frame (a file that decodes only in part is refused
    here, not in a stage), holding one frame at a time."""
    info, decoded = _decode(path)
    count = sum(1 for _ in decoded)
    fps = float(info.get("fps") or 0)
    if not count or not fps > 0:
        raise VideoError(f"{path}: the video has no frames" if not count else f"{path}: no frame rate")
    w, h = info["size"]
    return VideoProbe(int(w), int(h), fps, count)


def read_clip(video: str | Path, meta: VideoMeta) -> np.ndarray:
    """A clip's frames, checked against its metadata: resolution, fps and frame count (a truncated
    file or dropped frames are errors, not shorter clips)."""
    frames, fps = read_video(video)
    if (frames.shape[2], frames.shape[1]) != (meta.width, meta.height):
        raise VideoError(
            f"{video}: frames are {frames.shape[2]}×{frames.shape[1]}, metadata says {meta.width}×{meta.height}"
        )
    if abs(fps - meta.fps) > 1e-3:
        raise VideoError(f"{video}: {fps:g} fps, metadata says {meta.fps:g}")
    if len(frames) != meta.num_frames:
        raise VideoError(f"{video}: {len(frames)} frames, metadata says {meta.num_frames} (truncated or dropped)")
    return frames
