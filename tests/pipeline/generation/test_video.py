"""The `sim` generator's videos: playable H.264 mp4, metadata that describes them, a known truth."""

from __future__ import annotations

import csv
import json
import subprocess

import imageio_ffmpeg
import numpy as np
import pytest
import torch

from pipeline.generation.backend import SimGenerator, canonical_reference
from pipeline.generation.finetune_set import export_finetune_set, orbit_views
from pipeline.generation.render import SceneRenderer
from pipeline.generation.video_io import VideoError, VideoMeta, read_video, write_mp4
from pipeline.motion.formats import read_motions
from pipeline.prompts.proposal import parse_prompt
from pipeline.robot.kinematics import ForwardKinematics


@pytest.fixture(scope="module")
def generated(go2, small_camera, tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    reference = canonical_reference(go2, small_camera)
    result = SimGenerator(go2).generate(
        parse_prompt("sit down, then wave your right paw"), reference, small_camera, seed=4, out_dir=out
    )
    return result, reference


def test_the_video_plays_as_h264_at_24fps_with_its_metadata(generated):
    result, _ = generated
    frames, fps = read_video(result.video)
    assert fps == 24.0 and frames.shape[1:] == (240, 416, 3)
    meta = VideoMeta.read(result.meta_path)
    assert meta.num_frames == len(frames) and meta.generator == "sim" and meta.seed == 4
    assert meta.prompt["instruction"] == "Sit down, then wave your right front paw."
    assert meta.prompt["generation_prompt"].startswith("Using the given image")
    probe = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(result.video)], capture_output=True, text=True
    )
    assert "h264" in probe.stderr and "yuv420p" in probe.stderr


def test_frame_0_is_the_reference_image(generated):
    result, reference = generated
    frames, _ = read_video(result.video)
    assert np.abs(frames[0].astype(int) - reference.astype(int)).mean() < 3.0  # H.264 is lossy, barely


def test_the_truth_is_frame_aligned_and_the_camera_puts_the_robot_where_it_is(go2, generated, small_camera):
    result, _ = generated
    frames, _ = read_video(result.video)
    (truth,) = read_motions(result.truth)
    assert truth.num_frames == len(frames) and truth.fps == 24.0
    camera = VideoMeta.read(result.meta_path).camera_model()
    assert camera == small_camera
    with SceneRenderer(go2, camera) as renderer:
        background = renderer.background().astype(int)
    fk = ForwardKinematics(go2, dtype=torch.float64)
    on_robot = []
    for t in np.linspace(0, len(frames) - 1, 8).astype(int):
        pixels = camera.project_np(fk.landmarks(torch.tensor(truth.states[t])).numpy()).astype(int)
        changed = np.abs(frames[t].astype(int) - background).sum(-1) > 40  # where the robot is
        on_robot += [changed[v, u] for u, v in pixels]
    assert np.mean(on_robot) > 0.9, f"only {np.mean(on_robot):.0%} of projected landmarks fall on the robot"


def test_broken_videos_fail_clearly(tmp_path):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"\x00" * 100)
    with pytest.raises(VideoError):
        read_video(bad)
    with pytest.raises(VideoError, match="no such video"):
        read_video(tmp_path / "none.mp4")
    with pytest.raises(VideoError, match="even"):
        write_mp4([np.zeros((11, 10, 3), np.uint8)], tmp_path / "odd.mp4", 24)
    (tmp_path / "meta.json").write_text(json.dumps({"fps": 24}))
    with pytest.raises(VideoError, match="unreadable video metadata"):
        VideoMeta.read(tmp_path / "meta.json")


def test_finetune_set_layout(go2, tmp_path, small_camera):
    views = orbit_views(go2, 3, seed=1)
    assert views[0] == go2.canonical_camera and len({v.position for v in views}) == 3
    # a short prompt: each view is a full-size clip rendered with multisampling
    csv_path = export_finetune_set(go2, [parse_prompt("nod once quickly")], views=2, out_dir=tmp_path, seed=3)
    rows = list(csv.DictReader(csv_path.open()))
    assert [list(r) for r in rows] == [["video", "prompt"]] * 2
    for row in rows:
        frames, fps = read_video(tmp_path / row["video"])
        assert fps == 24.0 and frames.shape[1:] == (480, 832, 3)
        assert row["prompt"].startswith("Using the given image as the first and last frame")
        meta = VideoMeta.read((tmp_path / row["video"]).with_suffix(".json"))
        assert meta.num_frames == len(frames)
