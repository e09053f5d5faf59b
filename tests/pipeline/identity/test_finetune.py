"""``Finetuner``: bank, margin calibration, checkpoints every N steps, resume, and a LoRA the generator loads."""

from __future__ import annotations

import json
import shutil

import pytest
import torch

from pipeline.identity.encoders import Dinov2Encoder
from pipeline.identity.finetune import FinetuneConfig, Finetuner, load_bank
from pipeline.identity.finetune_data import FinetuneDataError, fitting_clips, frame_indices, read_finetune_set
from pipeline.identity.wan_lora import StepSettings

TINY = dict(learning_rate=5e-3, rank=4, num_frames=9, height=16, width=16, calibration_batches=2,
            max_sequence_length=16, dtype="float32", gradient_checkpointing=False,
            step=StepSettings(ic_frames=4))  # fmt: skip


def _run(tiny_wan22, tiny_dinov2, data, out, steps: int, **kw):
    cfg = FinetuneConfig(steps=steps, checkpoint_every=3, **{**TINY, **kw})
    logs: list[str] = []
    result = Finetuner(cfg, data, tiny_wan22, Dinov2Encoder(tiny_dinov2), out).run(log=logs.append)
    return result, logs


def test_a_run_writes_the_lora_the_bank_and_checkpoints_and_resumes_from_the_latest(
    tiny_wan22, tiny_dinov2, tiny_finetune_set, tmp_path
):
    out = tmp_path / "lora"
    result, logs = _run(tiny_wan22, tiny_dinov2, tiny_finetune_set, out, steps=4)
    assert (out / "pytorch_lora_weights.safetensors").is_file()
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["step-000003", "step-000004"]
    assert 0 < result.margin <= 1 and any("IC margin" in line for line in logs)  # calibrated on the base model
    bank = torch.load(out / "bank.pt")
    assert bank["tau"] == 0.8 and bank["report"][-1]["n"] == "all" and bank["report"][-1]["coverage"] == 1.0
    assert load_bank(out / "bank.pt").shape[1] == 32
    summary = json.loads((out / "finetune.json").read_text())
    assert len(summary["losses"]) == 4 and all(torch.isfinite(torch.tensor(r["total"])) for r in summary["losses"])

    # Interrupted after step 3: a new run with a larger budget continues from there, with the same margin.
    shutil.rmtree(out / "checkpoints" / "step-000004")
    resumed, logs = _run(tiny_wan22, tiny_dinov2, tiny_finetune_set, out, steps=6)
    assert any("resumed from step-000003" in line for line in logs)
    assert any("appearance bank from" in line for line in logs)  # the bank the margin was set on
    assert [r["step"] for r in resumed.losses] == [4, 5, 6] and resumed.margin == pytest.approx(result.margin)


def test_a_given_margin_skips_calibration(tiny_wan22, tiny_dinov2, tiny_finetune_set, tmp_path):
    result, _ = _run(tiny_wan22, tiny_dinov2, tiny_finetune_set, tmp_path / "lora", steps=1, margin=0.42)
    assert result.margin == 0.42


def test_a_broken_finetune_set_is_refused_with_what_is_wrong(tmp_path, tiny_finetune_set):
    with pytest.raises(FinetuneDataError, match=r"no metadata\.csv"):
        read_finetune_set(tmp_path)
    broken = tmp_path / "set"
    shutil.copytree(tiny_finetune_set, broken)
    (broken / "videos" / "00001.mp4").unlink()
    with pytest.raises(FinetuneDataError, match=r"1 videos not found: line 3: videos/00001\.mp4"):
        read_finetune_set(broken)
    (broken / "metadata.csv").write_text("clip,text\nvideos/00000.mp4,sit\n")
    with pytest.raises(FinetuneDataError, match="needs the columns video,prompt"):
        read_finetune_set(broken)


def test_clips_are_resampled_from_frame_0_and_hold_their_last_frame():
    assert frame_indices(24.0, 100, 5, 16.0).tolist() == [0, 2, 3, 4, 6]  # 24 → 16 fps
    assert frame_indices(16.0, 3, 5, 16.0).tolist() == [0, 1, 2, 2, 2]


def test_a_clip_longer_than_the_window_is_left_out_never_cut(tiny_wan22, tiny_dinov2, tiny_finetune_set, tmp_path):
    clips = read_finetune_set(tiny_finetune_set)  # 8 frames at 24 fps
    assert fitting_clips(clips, num_frames=9, fps=24.0) == (clips, [])
    assert fitting_clips(clips, num_frames=5, fps=24.0) == ([], clips)
    with pytest.raises(FinetuneDataError, match=r"no clip fits the training window \(5 frames at 24 fps\)"):
        _run(tiny_wan22, tiny_dinov2, tiny_finetune_set, tmp_path / "lora", steps=1, num_frames=5)
