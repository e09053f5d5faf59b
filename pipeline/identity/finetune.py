"""``unimo finetune wan22``: the robot LoRA on Wan2.2's low-noise expert, with the Identity Consistency loss.

Order of work: read the fine-tuning set; build the appearance bank from its frames (stride 4, frozen
encoder, greedy cover, top N) unless one is given; embed the prompts once and drop the text encoder;
set the IC margin (given, from baseline videos, or from the un-adapted model's clean estimates on the
first batches — a calibration pass over baseline generations); then train with accelerate (one process
per GPU under ``accelerate launch``/``torchrun``), checkpointing every ``checkpoint_every`` steps. A run
that finds checkpoints in its output folder resumes from the latest.

Outputs in ``out_dir``: ``pytorch_lora_weights.safetensors`` (loadable by the Wan generator and by
diffusers' ``load_lora_weights(..., load_into_transformer_2=True)``), ``bank.pt``, ``finetune.json``,
and ``checkpoints/step-NNNNNN/`` (the LoRA, optimiser state, step and margin).
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from pipeline.generation.wan import load_wan_pipeline, torch_dtype
from pipeline.identity.bank import build_bank, greedy_cover_order, report
from pipeline.identity.encoders import ImageEncoder
from pipeline.identity.finetune_data import ClipDataset, FinetuneDataError, fitting_clips, read_finetune_set
from pipeline.identity.loss import calibrate_margin, nearest_bank_similarity
from pipeline.identity.video_metrics import frame_features
from pipeline.identity.wan_lora import LowNoiseStep, StepSettings, add_robot_lora


@dataclass(frozen=True)
class FinetuneConfig:
    steps: int = 2000
    learning_rate: float = 1e-4
    rank: int = 32
    batch_size: int = 1
    # The training window: the generator's clip (832×480, 24 fps, 241 frames); longer clips are left out.
    num_frames: int = 241
    fps: float = 24.0
    height: int = 480
    width: int = 832
    step: StepSettings = field(default_factory=StepSettings)
    bank_size: int = 20
    bank_tau: float = 0.8
    bank_stride: int = 4
    margin: float | None = None  # None: calibrated
    margin_quantile: float = 0.5
    calibration_batches: int = 8
    checkpoint_every: int = 200
    gradient_checkpointing: bool = True
    mixed_precision: str = "no"  # "bf16" on GPUs
    dtype: str = "bfloat16"  # of the frozen weights
    max_sequence_length: int = 512
    seed: int = 0


@dataclass
class FinetuneResult:
    out_dir: Path
    steps: int
    margin: float
    losses: list[dict[str, float]]  # per step: total, flow_matching, identity, sigma


ProgressFn = Callable[[int, int, dict[str, float]], None]


def embed_pool(encoder: ImageEncoder, videos: list[Path], stride: int, device: str) -> torch.Tensor:
    """Features of every ``stride``-th frame of the videos (the bank's pool)."""
    return torch.from_numpy(frame_features(videos, encoder, stride, batch=64, device=device))


def save_bank(path: Path | None, features: torch.Tensor, size: int, tau: float) -> tuple[torch.Tensor, list[dict]]:
    """Bank of ``size`` by greedy cover, saved (unless ``path`` is None) with the coverage table at N = 10, 20,
    50 and all."""
    order = greedy_cover_order(features, tau)
    bank, _ = build_bank(features, size, tau)
    table = []
    for n in sorted({min(10, len(order)), min(20, len(order)), min(50, len(order)), len(order)}):
        r = report(features, torch.nn.functional.normalize(features[order[:n]], dim=-1), tau)
        table.append(
            {"n": "all" if n == len(order) else n, "coverage": r.coverage, "mean_similarity": r.mean_similarity}
        )
    if path is not None:
        torch.save({"bank": bank, "order": order[:size], "tau": tau, "pool": len(features), "report": table}, path)
    return bank, table


def load_bank(path: str | Path) -> torch.Tensor:
    data = torch.load(path, map_location="cpu", weights_only=True)
    return data["bank"] if isinstance(data, dict) else data


def margin_from_videos(
    encoder: ImageEncoder, bank: torch.Tensor, videos: list[Path], quantile: float, device: str
) -> float:
    """The margin from real baseline generations (videos of the un-adapted model)."""
    sims = nearest_bank_similarity(embed_pool(encoder, videos, 1, device), bank)
    return calibrate_margin(sims, quantile)


def _checkpoints(out_dir: Path) -> list[Path]:
    return sorted((out_dir / "checkpoints").glob("step-*"))


class Finetuner:
    def __init__(self, cfg: FinetuneConfig, data_dir: Path, weights: Path, encoder: ImageEncoder, out_dir: Path,
                 bank: torch.Tensor | None = None, baseline_videos: list[Path] | None = None):  # fmt: skip
        self.cfg, self.data_dir, self.weights, self.out_dir = cfg, Path(data_dir), Path(weights), Path(out_dir)
        self.encoder, self.bank, self.baseline_videos = encoder, bank, baseline_videos

    def run(self, progress: ProgressFn | None = None, log: Callable[[str], None] = print) -> FinetuneResult:
        from accelerate import Accelerator
        from diffusers import WanImageToVideoPipeline
        from peft.utils import get_peft_model_state_dict, set_peft_model_state_dict

        cfg = self.cfg
        accelerator = Accelerator(mixed_precision=cfg.mixed_precision)
        device = accelerator.device
        torch.manual_seed(cfg.seed + accelerator.process_index)
        random.seed(cfg.seed + accelerator.process_index)
        clips, too_long = fitting_clips(read_finetune_set(self.data_dir), cfg.num_frames, cfg.fps)
        window = f"{cfg.num_frames} frames at {cfg.fps:g} fps"
        if too_long:
            log(f"left out {len(too_long)} clips longer than the window ({window}); e.g. {too_long[0].video.name}")
        if not clips:
            raise FinetuneDataError(f"{self.data_dir}: no clip fits the training window ({window})")
        self.out_dir.mkdir(parents=True, exist_ok=True)
        encoder = self.encoder.to(device)
        kept = self.bank is None and bool(_checkpoints(self.out_dir)) and (self.out_dir / "bank.pt").is_file()
        if kept:  # a resumed run keeps the bank its margin was set on
            self.bank = load_bank(self.out_dir / "bank.pt")
            log(f"appearance bank from {self.out_dir / 'bank.pt'} ({len(self.bank)} frames)")

        if self.bank is None:
            features = embed_pool(encoder, [c.video for c in clips], cfg.bank_stride, str(device))
            path = self.out_dir / "bank.pt" if accelerator.is_main_process else None  # every process builds it
            self.bank, table = save_bank(path, features, cfg.bank_size, cfg.bank_tau)
            rows = (
                f"N={r['n']}: coverage {100 * r['coverage']:.1f} %, mean sim {r['mean_similarity']:.3f}" for r in table
            )
            log(f"appearance bank: {len(self.bank)} of {len(features)} frames; " + ", ".join(rows))
        elif accelerator.is_main_process and not kept:
            torch.save({"bank": self.bank}, self.out_dir / "bank.pt")
        bank = self.bank.to(device)

        pipe = load_wan_pipeline(self.weights, torch_dtype(cfg.dtype), low_noise_only=True)
        pipe.vae.to(device)
        pipe.text_encoder.to(device)
        prompts = sorted({c.prompt for c in clips} | {""})
        with torch.no_grad():
            embeds = {
                p: pipe.encode_prompt(p, do_classifier_free_guidance=False, max_sequence_length=cfg.max_sequence_length,
                                      device=device)[0].cpu()
                for p in prompts
            }  # fmt: skip
        pipe.text_encoder = None  # embeddings are cached; free its memory
        transformer = pipe.transformer_2.to(device)
        params = add_robot_lora(transformer, cfg.rank)
        if cfg.gradient_checkpointing:
            transformer.enable_gradient_checkpointing()
        step_fn = LowNoiseStep(pipe, encoder, bank, cfg.step)
        optimizer = torch.optim.AdamW(params, lr=cfg.learning_rate, weight_decay=1e-4)
        loader = torch.utils.data.DataLoader(
            ClipDataset(clips, cfg.num_frames, cfg.fps, cfg.height, cfg.width), batch_size=cfg.batch_size, shuffle=True,
            generator=torch.Generator().manual_seed(cfg.seed), drop_last=len(clips) >= cfg.batch_size,
        )  # fmt: skip
        transformer, optimizer, loader = accelerator.prepare(transformer, optimizer, loader)

        def batches():
            while True:
                yield from loader

        stream = batches()

        def embeds_for(prompts_: list[str]) -> torch.Tensor:
            drop = cfg.step.caption_dropout
            return torch.cat([embeds["" if random.random() < drop else p] for p in prompts_]).to(device)

        start, margin = 0, cfg.margin
        found = _checkpoints(self.out_dir)
        if found:
            state = torch.load(found[-1] / "state.pt", map_location="cpu", weights_only=True)
            set_peft_model_state_dict(accelerator.unwrap_model(transformer), state["lora"])
            optimizer.load_state_dict(state["optimizer"])
            start, margin = state["step"], state["margin"]
            torch.set_rng_state(state["rng"])
            log(f"resumed from {found[-1].name} (step {start}, margin {margin:.4f})")
        elif margin is None and self.baseline_videos:
            margin = margin_from_videos(encoder, bank, self.baseline_videos, cfg.margin_quantile, str(device))
        elif margin is None:
            margin = self._calibrate(step_fn, transformer, stream, embeds_for, device)
        log(f"IC margin {margin:.4f}")

        def save(step: int, folder: Path, resumable: bool = True) -> None:
            if not accelerator.is_main_process:
                return
            folder.mkdir(parents=True, exist_ok=True)
            lora = get_peft_model_state_dict(accelerator.unwrap_model(transformer))
            WanImageToVideoPipeline.save_lora_weights(folder, transformer_lora_layers=lora, safe_serialization=True)
            if resumable:
                torch.save({"lora": lora, "optimizer": optimizer.state_dict(), "step": step, "margin": margin,
                            "rng": torch.get_rng_state()}, folder / "state.pt")  # fmt: skip

        history: list[dict[str, float]] = []
        transformer.train()
        t0 = time.perf_counter()
        for step in range(start + 1, cfg.steps + 1):
            batch = next(stream)
            with accelerator.autocast():
                losses = step_fn.losses(transformer, batch["video"].to(device), embeds_for(batch["prompt"]), margin)
            accelerator.backward(losses.total)
            accelerator.clip_grad_norm_(params, 1.0)
            optimizer.step()
            optimizer.zero_grad(set_to_none=True)
            row = {"step": step, "total": losses.total.item(), "flow_matching": losses.flow_matching.item(),
                   "identity": losses.identity.item(), "sigma": losses.sigma.mean().item(),
                   "bank_similarity": losses.bank_similarity.mean().item()}  # fmt: skip
            history.append(row)
            if progress is not None:
                progress(step, cfg.steps, row)
            if step % cfg.checkpoint_every == 0 or step == cfg.steps:
                save(step, self.out_dir / "checkpoints" / f"step-{step:06d}")
        accelerator.wait_for_everyone()
        save(cfg.steps, self.out_dir, resumable=False)
        if accelerator.is_main_process:
            summary = {"config": asdict(cfg), "margin": margin, "weights": str(self.weights),
                       "data": str(self.data_dir), "resumed_from": start, "seconds": time.perf_counter() - t0,
                       "losses": history}  # fmt: skip
            (self.out_dir / "finetune.json").write_text(json.dumps(summary, indent=2))
        return FinetuneResult(self.out_dir, cfg.steps, margin, history)

    def _calibrate(self, step_fn: LowNoiseStep, transformer, stream, embeds_for, device) -> float:
        """Nearest-bank similarities of the un-adapted model's clean estimates (the LoRA starts at zero)."""
        sims = []
        with torch.no_grad():
            for _ in range(self.cfg.calibration_batches):
                batch = next(stream)
                out = step_fn.losses(transformer, batch["video"].to(device), embeds_for(batch["prompt"]), margin=0.0)
                sims.append(out.bank_similarity.cpu())
        return calibrate_margin(torch.cat(sims), self.cfg.margin_quantile)
