"""`unimo finetune wan22` then `unimo eval videos`, as a user chains them (tiny random models)."""

from __future__ import annotations

import json

import torch
from typer.testing import CliRunner

from api.cli.main import app
from pipeline.identity.feature_networks import InceptionV3Features, R3D18Features

runner = CliRunner()


def _finetune(data, weights, dinov2, out, *extra):
    args = ["finetune", "wan22", "--data", str(data), "--weights", str(weights), "--dinov2", str(dinov2),
            "-o", str(out), "--steps", "2", "--frames", "9", "--width", "16", "--height", "16", "--rank", "4",
            "--dtype", "float32", "--max-sequence-length", "16", "--checkpoint-every", "1",
            "--ic-latent-frames", "2", *extra]  # fmt: skip
    return runner.invoke(app, args)


def test_finetune_then_evaluate(tiny_wan22, tiny_dinov2, tiny_finetune_set, tmp_path):
    out = tmp_path / "lora"
    result = _finetune(tiny_finetune_set, tiny_wan22, tiny_dinov2, out)
    assert result.exit_code == 0, result.output
    assert "LoRA after 2 steps" in result.stdout and "appearance bank" in result.output
    assert (out / "pytorch_lora_weights.safetensors").is_file() and (out / "checkpoints" / "step-000001").is_dir()

    torch.manual_seed(0)
    torch.save(InceptionV3Features().state_dict(), tmp_path / "inception.pth")  # random: the numbers mean nothing
    torch.save(R3D18Features().state_dict(), tmp_path / "r3d.pth")
    videos = tiny_finetune_set / "videos"
    figures = tmp_path / "figures.json"
    result = runner.invoke(app, ["eval", "videos", str(videos), str(videos),
                                 "--inception", str(tmp_path / "inception.pth"),
                                 "--r3d", str(tmp_path / "r3d.pth"), "--dinov2", str(tiny_dinov2), "--bank",
                                 str(out / "bank.pt"), "--frame-stride", "5", "--clip-frames", "8",
                                 "--json", str(figures)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "FID" in result.stdout and "FVD" in result.stdout and "identity 00000.mp4" in result.stdout
    data = json.loads(figures.read_text())
    assert abs(data["fid"]) < 1e-3 and abs(data["fvd"]) < 1e-3  # a folder against itself
    assert set(data["identity"]) == {"00000.mp4", "00001.mp4", "00002.mp4"}


def _said(result) -> str:
    return " ".join(result.output.split())  # rich wraps long lines


def test_bad_input_is_refused_with_a_clear_message(tiny_wan22, tiny_dinov2, tmp_path):
    result = _finetune(tmp_path, tiny_wan22, tiny_dinov2, tmp_path / "lora")
    assert result.exit_code == 2 and "no metadata.csv" in _said(result)
    assert not (tmp_path / "lora").exists()  # refused before anything was loaded or written
    result = _finetune(tmp_path, tiny_wan22, tiny_dinov2, tmp_path / "lora", "--frames", "8")
    assert result.exit_code == 2 and "4k + 1" in _said(result)
    result = runner.invoke(app, ["eval", "videos", str(tmp_path), str(tmp_path)])
    assert result.exit_code == 2 and "--inception" in _said(result)
    result = runner.invoke(
        app, ["eval", "videos", str(tmp_path), str(tmp_path), "--inception", str(tmp_path / "x.pth")]
    )
    assert result.exit_code == 2 and "nothing is downloaded" in _said(result)
