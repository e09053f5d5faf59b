"""``unimo finetune wan22`` (the robot LoRA with the IC loss) and ``unimo eval videos`` (FID, FVD, identity)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from api.cli.common import err, progress_bar
from pipeline.identity.finetune import FinetuneConfig
from pipeline.identity.wan_lora import StepSettings

finetune_app = typer.Typer(help="Fine-tune video models on the robot.", no_args_is_help=True)
eval_app = typer.Typer(help="Evaluate generated data.", no_args_is_help=True)
console = Console()


@finetune_app.command("wan22")
def finetune_wan22(
    data: Annotated[Path, typer.Option(help="Fine-tuning set (from `unimo generate-finetune-set`)")],
    weights: Annotated[Path, typer.Option(help="Local Wan2.2-I2V-A14B diffusers folder")],
    out: Annotated[Path, typer.Option("-o", "--out", help="LoRA folder (resumes from its checkpoints)")],
    dinov2: Annotated[Path, typer.Option(help="Local DINOv2 folder (transformers) for the bank and the IC loss")],
    steps: Annotated[int, typer.Option()] = FinetuneConfig.steps,
    learning_rate: Annotated[float, typer.Option()] = FinetuneConfig.learning_rate,
    rank: Annotated[int, typer.Option(help="LoRA rank")] = FinetuneConfig.rank,
    ic_weight: Annotated[float, typer.Option(help="λ of the IC term")] = StepSettings.ic_weight,
    ic_frames: Annotated[int, typer.Option(help="Decoded frames the IC term looks at")] = StepSettings.ic_frames,
    ic_latent_frames: Annotated[
        int | None, typer.Option(help="Decode only the first k latent frames for the IC term (memory)")
    ] = None,
    caption_dropout: Annotated[
        float, typer.Option(help="Share of steps on the empty prompt")
    ] = StepSettings.caption_dropout,
    margin: Annotated[float | None, typer.Option(help="IC margin (default: calibrated)")] = None,
    baseline_videos: Annotated[Path | None, typer.Option(help="Calibrate the margin on these generations")] = None,
    bank: Annotated[Path | None, typer.Option(help="A bank.pt to use instead of building one")] = None,
    bank_size: Annotated[int, typer.Option()] = FinetuneConfig.bank_size,
    frames: Annotated[
        int, typer.Option(help="Frames of the training window (4k + 1); longer clips are left out")
    ] = FinetuneConfig.num_frames,
    fps: Annotated[float, typer.Option(help="Frame rate of the training window")] = FinetuneConfig.fps,
    width: Annotated[int, typer.Option()] = FinetuneConfig.width,
    height: Annotated[int, typer.Option()] = FinetuneConfig.height,
    checkpoint_every: Annotated[int, typer.Option()] = FinetuneConfig.checkpoint_every,
    dtype: Annotated[str, typer.Option(help="Frozen weights: bfloat16, float16 or float32")] = FinetuneConfig.dtype,
    mixed_precision: Annotated[
        str, typer.Option(help="no, bf16 or fp16 (accelerate)")
    ] = FinetuneConfig.mixed_precision,
    max_sequence_length: Annotated[int, typer.Option()] = FinetuneConfig.max_sequence_length,
    seed: Annotated[int, typer.Option()] = FinetuneConfig.seed,
) -> None:
    """Train the robot LoRA on the low-noise expert with L_FM + λ·L_IC.

    Several GPUs: `accelerate launch -m api.cli.main finetune wan22 ...` (one process per GPU).
    """
    from pipeline.identity.encoders import Dinov2Encoder
    from pipeline.identity.finetune import Finetuner, load_bank
    from pipeline.identity.finetune_data import FinetuneDataError, read_finetune_set
    from pipeline.identity.video_metrics import list_clips

    if (frames - 1) % 4:
        raise typer.BadParameter(f"must be 4k + 1, got {frames}", param_hint="--frames")
    cfg = FinetuneConfig(
        steps=steps, learning_rate=learning_rate, rank=rank, num_frames=frames, fps=fps, width=width, height=height,
        step=StepSettings(ic_weight=ic_weight, ic_frames=ic_frames, ic_latent_frames=ic_latent_frames,
                          caption_dropout=caption_dropout),
        bank_size=bank_size, margin=margin,
        checkpoint_every=checkpoint_every, dtype=dtype, mixed_precision=mixed_precision,
        max_sequence_length=max_sequence_length, seed=seed,
    )  # fmt: skip
    try:
        read_finetune_set(data)  # refuse a broken set before any weights load
        trainer = Finetuner(cfg, data, weights, Dinov2Encoder(dinov2), out,
                            bank=load_bank(bank) if bank else None,
                            baseline_videos=list_clips(baseline_videos) if baseline_videos else None)  # fmt: skip
        with progress_bar() as progress:
            task = progress.add_task("fine-tuning", total=steps, note="")

            def update(step: int, total: int, row: dict[str, float]) -> None:
                note = f"FM {row['flow_matching']:.3f}  IC {row['identity']:.3f}  bank sim {row['bank_similarity']:.3f}"
                progress.update(task, completed=step, note=note)

            result = trainer.run(update, log=err.print)
    except (FileNotFoundError, FinetuneDataError, ValueError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    console.print(f"LoRA after {result.steps} steps (IC margin {result.margin:.4f}) in {result.out_dir}")


@eval_app.command("videos")
def eval_videos(
    generated: Annotated[Path, typer.Argument(help="Folder of generated .mp4 clips")],
    reference: Annotated[Path, typer.Argument(help="Folder of reference .mp4 clips")],
    inception: Annotated[Path | None, typer.Option(help="torchvision InceptionV3 checkpoint (.pth) for FID")] = None,
    r3d: Annotated[Path | None, typer.Option(help="torchvision R3D-18 checkpoint (.pth) for FVD")] = None,
    dinov2: Annotated[Path | None, typer.Option(help="Local DINOv2 folder for the identity score")] = None,
    bank: Annotated[Path | None, typer.Option(help="bank.pt from `unimo finetune wan22`")] = None,
    frame_stride: Annotated[int, typer.Option(help="FID uses every n-th frame")] = 1,
    clip_frames: Annotated[int, typer.Option(help="FVD window length")] = 16,
    device: Annotated[str, typer.Option()] = "cpu",
    json_out: Annotated[Path | None, typer.Option("--json", help="Also write the figures here")] = None,
) -> None:
    """FID (InceptionV3), FVD (R3D-18) and per-clip identity consistency. Real numbers need the real weights."""
    from pipeline.identity.encoders import Dinov2Encoder
    from pipeline.identity.feature_networks import InceptionV3Features, R3D18Features, load_network
    from pipeline.identity.finetune import load_bank
    from pipeline.identity.video_metrics import evaluate_videos

    if inception is None and r3d is None and not (dinov2 and bank):
        raise typer.BadParameter("give --inception (FID), --r3d (FVD) and/or --dinov2 with --bank (identity)")
    if (dinov2 is None) != (bank is None):
        raise typer.BadParameter("the identity score needs both --dinov2 and --bank")
    try:
        result = evaluate_videos(
            generated, reference,
            inception=load_network(InceptionV3Features, inception, "InceptionV3").to(device) if inception else None,
            r3d=load_network(R3D18Features, r3d, "R3D-18").to(device) if r3d else None,
            identity_encoder=Dinov2Encoder(dinov2).to(device) if dinov2 else None,
            bank=load_bank(bank) if bank else None,
            frame_stride=frame_stride, clip_frames=clip_frames, device=device,
        )  # fmt: skip
    except (FileNotFoundError, ValueError, RuntimeError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    table = Table(title=f"{result.generated} generated vs {result.reference} reference clips")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for name, value in (("FID", result.fid), ("FVD", result.fvd), ("identity (mean)", result.mean_identity)):
        if value is not None:
            table.add_row(name, f"{value:.4f}")
    for clip, score in result.identity.items():
        table.add_row(f"  identity {clip}", f"{score:.4f}")
    console.print(table)
    if json_out:
        json_out.write_text(json.dumps({"fid": result.fid, "fvd": result.fvd, "identity": result.identity,
                                        "mean_identity": result.mean_identity}, indent=2))  # fmt: skip
