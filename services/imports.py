"""Videos a batch brings instead of generating them: uploads into the artifact store, and each clip's metadata.

A clip enters the store by ``POST /uploads`` (under ``uploads/k{api key}/``, named by its content), or an operator
puts it under ``imports/`` with their own tools. A batch's prompt may then name it: its motion skips generation and
enters the lifecycle at the first stage after it, with the same gates, funnel and dataset as a generated clip.
A submitter may name its own uploads and the operator's imports, never another key's uploads.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from pipeline.generation.video_io import VideoError, VideoMeta, VideoProbe, probe_video
from pipeline.robot.camera import Camera
from pipeline.robot.description import load_description
from workers.artifacts import ArtifactError, ArtifactStore, check_key
from workers.contract import Artifact
from workers.deployment import Deployment

UPLOADS = "uploads"
IMPORTS = "imports"  # the operator's: any submitter may name what is here
META = "video_meta"


class VideoImportError(ValueError):
    """A clip that cannot join a batch: not allowed, missing, not a video, or over the limits."""


@dataclass(frozen=True)
class VideoIn:
    """A prompt's clip: its key in the artifact store, and the camera that filmed it (default: the robot's
    canonical camera at the clip's resolution)."""

    key: str
    camera: Camera | None = None


@dataclass(frozen=True)
class Upload:
    key: str
    bytes: int
    sha256: str
    probe: VideoProbe


def _probe_key(key: str) -> str:
    return f"{key}.probe.json"


def store_upload(artifacts: ArtifactStore, owner: int, path: Path, max_frames: int) -> Upload:
    """Check that ``path`` is a whole video within ``max_frames`` and store it under the owner's uploads, named by
    its content (uploading a clip twice gives the same key)."""
    try:
        probe = probe_video(path)
    except VideoError as exc:
        raise VideoImportError(f"not a readable video: {str(exc).split(': ', 1)[-1]}") from None
    _check_frames(probe, max_frames)
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    key = f"{UPLOADS}/k{owner}/{digest.hexdigest()[:32]}.mp4"
    artifacts.put_file(key, str(path))
    artifacts.put_bytes(_probe_key(key), json.dumps(asdict(probe)).encode())
    return Upload(key, path.stat().st_size, digest.hexdigest(), probe)


def _check_frames(probe: VideoProbe, max_frames: int) -> None:
    if probe.num_frames > max_frames:
        raise VideoImportError(f"the video has {probe.num_frames} frames, at most {max_frames} are taken (trim it)")


def imported_outputs(
    artifacts: ArtifactStore,
    deployment: Deployment,
    video: VideoIn,
    owner: int | None,
    robot: str,
    prompt: str,
    max_frames: int,
) -> dict[str, str]:
    """The artifacts generation would have made for this clip: the video itself and its metadata (written now),
    by name. ``owner`` None: a local caller (the CLI on this machine) may name any upload."""
    try:
        key = check_key(video.key)
    except ArtifactError as exc:
        raise VideoImportError(str(exc)) from None
    own = f"{UPLOADS}/k{owner}/" if owner is not None else f"{UPLOADS}/"
    if not (key.startswith(own) or key.startswith(f"{IMPORTS}/")):
        raise VideoImportError(f"{key!r}: a batch may name its own uploads ({own}…) or the operator's {IMPORTS}/…")
    if not key.endswith(".mp4") or not artifacts.exists(key):
        raise VideoImportError(f"{key!r}: no such video in the artifact store")
    probe = _probe(artifacts, key)
    _check_frames(probe, max_frames)
    camera = video.camera or Camera.from_spec(load_description(deployment.robot(robot).description).camera)
    meta = VideoMeta.external(probe, camera, robot, prompt, key)
    text = json.dumps(asdict(meta), indent=2, sort_keys=True).encode()
    meta_key = f"{META}/{hashlib.sha256(text).hexdigest()[:32]}.json"
    artifacts.put_bytes(meta_key, text)
    return {Artifact.VIDEO: key, Artifact.VIDEO_META: meta_key}


def _probe(artifacts: ArtifactStore, key: str) -> VideoProbe:
    """An upload's probe, stored beside it; an operator's import is decoded once here."""
    if artifacts.exists(_probe_key(key)):
        return VideoProbe(**json.loads(artifacts.get_bytes(_probe_key(key))))
    with tempfile.TemporaryDirectory() as tmp:
        local = artifacts.path(key) if artifacts.is_local else artifacts.get_file(key, f"{tmp}/clip.mp4")
        try:
            return probe_video(local)
        except VideoError as exc:
            raise VideoImportError(f"{key!r}: not a readable video: {str(exc).split(': ', 1)[-1]}") from None


def camera_of(data: dict[str, Any]) -> Camera:
    """A camera JSON (width, height, fovy, position, rotation), with a clear error."""
    try:
        return Camera.from_dict(data)
    except (KeyError, TypeError, ValueError) as exc:
        raise VideoImportError(f"not a camera (width, height, fovy, position, rotation): {exc}") from None
