"""`unimo keypoints make-data`, `unimo keypoints train` and `unimo extract` as a user chains them."""

from __future__ import annotations

import json
import subprocess

import imageio_ffmpeg
import pytest
from typer.testing import CliRunner

from api.cli.main import app
from pipeline.motion.formats import read_motions

runner = CliRunner()


def test_data_train_and_extract(tmp_path):
    data, model, clip = tmp_path / "data", tmp_path / "model", tmp_path / "clip"
    assert (
        runner.invoke(app, ["keypoints", "make-data", "-o", str(data), "--count", "16", "--crop", "128"]).exit_code == 0
    )
    assert json.loads((data / "info.json").read_text())["count"] == 16
    result = runner.invoke(
        app, ["keypoints", "train", "--data", str(data), "-o", str(model), "--steps", "4", "--batch", "8", "--small"]
    )
    assert result.exit_code == 0, result.output
    import torch

    config = torch.load(model / "keypoints.pt", weights_only=True)["config"]
    assert tuple(config["widths"]) == (16, 32, 64, 128) and config["crop"] == 128  # the CPU recipe's architecture
    assert runner.invoke(app, ["generate", "nod", "-o", str(clip)]).exit_code == 0
    out = tmp_path / "motion.npz"
    result = runner.invoke(
        app, ["extract", str(clip / "video.mp4"), "--model", str(model / "keypoints.pt"), "-o", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert "reprojection mean" in result.stdout
    (motion,) = read_motions(out)
    assert motion.fps == 50.0 and motion.meta["source"].endswith("video.mp4")


def test_a_video_we_did_not_make_is_extracted_at_its_own_size_and_rate(tmp_path):
    """No metadata beside it: the canonical camera at the video's resolution; or the camera a JSON names."""
    clip = tmp_path / "clip"
    assert runner.invoke(app, ["generate", "nod", "-o", str(clip)]).exit_code == 0
    theirs = tmp_path / "theirs.mp4"  # as another video model might hand it over: another size and frame rate
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-i", str(clip / "video.mp4"),
                    "-vf", "scale=624:360", "-r", "30", "-c:v", "libx264", str(theirs)], check=True)  # fmt: skip
    out = tmp_path / "motion.npz"
    result = runner.invoke(app, ["extract", str(theirs), "-o", str(out)])
    assert result.exit_code == 0, result.output
    mean_px = float(result.stdout.split("reprojection mean")[1].split("px")[0])
    assert mean_px < 20 * 624 / 832, result.stdout  # the geometric gate's limit, at this size
    (motion,) = read_motions(out)
    assert motion.fps == 50.0 and motion.duration == pytest.approx(
        json.loads((clip / "video.json").read_text())["num_frames"] / 24, abs=0.1
    )

    # The camera a JSON names (the clip's own, at its own size), on the clip's first half second.
    camera = json.loads((clip / "video.json").read_text())["camera"]
    camera_file = tmp_path / "cam.json"
    camera_file.write_text(json.dumps({k: camera[k] for k in ("width", "height", "fovy", "position", "rotation")}))
    start = tmp_path / "start.mp4"
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-i", str(clip / "video.mp4"),
                    "-frames:v", "12", "-c:v", "libx264", str(start)], check=True)  # fmt: skip
    result = runner.invoke(app, ["extract", str(start), "--camera", str(camera_file), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert float(result.stdout.split("reprojection mean")[1].split("px")[0]) < 20, result.stdout


def test_extract_of_a_broken_video_or_camera_or_without_a_model_fails_clearly(tmp_path):
    video = tmp_path / "v.mp4"
    video.write_bytes(b"")
    result = runner.invoke(app, ["extract", str(video)])
    assert result.exit_code == 1 and "unreadable video" in result.stderr
    camera = tmp_path / "cam.json"
    camera.write_text(json.dumps({"width": 832}))
    result = runner.invoke(app, ["extract", str(video), "--camera", str(camera)])
    assert result.exit_code == 1 and "not a camera" in result.stderr
    readable = tmp_path / "readable.mp4"  # a video that opens, so that the missing model is what fails
    source = ["-f", "lavfi", "-i", "testsrc=size=64x48:rate=24", "-frames:v", "3"]
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", *source, str(readable)], check=True)
    result = runner.invoke(app, ["extract", str(readable), "--model", str(tmp_path / "none.pt")])
    assert result.exit_code == 1 and "no keypoint model" in result.stderr
