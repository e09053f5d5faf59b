"""`unimo keypoints make-data`, `unimo keypoints train` and `unimo extract` as a user chains them."""

from __future__ import annotations

import json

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


def test_extract_without_a_model_or_metadata_fails_clearly(tmp_path):
    video = tmp_path / "v.mp4"
    video.write_bytes(b"")
    result = runner.invoke(app, ["extract", str(video), "--model", str(tmp_path / "none.pt")])
    assert result.exit_code == 1 and "metadata" in result.stderr
