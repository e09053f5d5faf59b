"""`unimo prompts propose`, `unimo generate` and `unimo generate-finetune-set` as a user runs them."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from api.cli.main import app
from pipeline.generation.video_io import VideoMeta, read_video

runner = CliRunner()


def test_prompts_propose_prints_prompts_and_json_lines():
    result = runner.invoke(app, ["prompts", "propose", "-n", "20", "--seed", "4"])
    assert result.exit_code == 0 and "20 prompts (seed 4)" in result.stdout
    lines = runner.invoke(app, ["prompts", "propose", "-n", "3", "--json"]).stdout.strip().splitlines()
    fields = {"text", "generation_prompt", "instruction", "description", "behaviours"}  # what `submit -f` takes
    assert [set(json.loads(line)) for line in lines] == [fields] * 3


def test_generate_writes_a_video_with_its_metadata_and_truth(tmp_path):
    result = runner.invoke(app, ["generate", "nod twice, then wag your tail", "-o", str(tmp_path), "--seed", "2"])
    assert result.exit_code == 0, result.output
    assert "Nod twice, then wiggle your hips." in result.stdout.replace("\n", " ")
    frames, fps = read_video(tmp_path / "video.mp4")
    assert fps == 24 and frames.shape[1:] == (480, 832, 3)
    assert VideoMeta.read(tmp_path / "video.json").num_frames == len(frames)
    assert (tmp_path / "truth.npz").exists() and (tmp_path / "reference.png").exists()


def test_generate_refuses_a_prompt_it_cannot_play(tmp_path):
    result = runner.invoke(app, ["generate", "recite a poem", "-o", str(tmp_path)])
    assert result.exit_code == 1 and "no known behaviour" in result.stderr


def test_generate_finetune_set(tmp_path):
    # One clip: the set's layout over several views is tests/pipeline/generation/test_video.py's.
    result = runner.invoke(app, ["generate-finetune-set", "--motions", "1", "--views", "1", "-o", str(tmp_path)])
    assert result.exit_code == 0, result.output
    lines = (tmp_path / "metadata.csv").read_text().splitlines()
    assert lines[0] == "video,prompt" and len(lines) == 2
