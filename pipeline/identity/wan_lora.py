"""One training step of the robot LoRA on Wan2.2's low-noise expert: L = L_FM + λ·L_IC.

Flow matching on the low-noise share of the shift-5 schedule (``flow_matching``), first-frame I2V
conditioning exactly as diffusers' pipeline builds it at inference (mask + VAE latents of the first
frame), and the Identity Consistency term on the decoded clean estimate: x̂0 = x_t − σ·v̂ goes through
the frozen VAE decoder, T frames are subsampled and embedded by the frozen image encoder, and each must
lie within the margin of some appearance-bank entry. Only the LoRA weights train; the IC gradient
reaches them through the VAE decode.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from pipeline.identity.encoders import ImageEncoder
from pipeline.identity.flow_matching import FlowSchedule, clean_estimate, model_timestep, noisy, velocity_target
from pipeline.identity.loss import identity_consistency_loss, nearest_bank_similarity

# The attention projections and feed-forward layers of every block (self- and cross-attention).
LORA_TARGETS = ("to_q", "to_k", "to_v", "to_out.0", "ffn.net.0.proj", "ffn.net.2")


@dataclass(frozen=True)
class StepSettings:
    ic_weight: float = 0.5  # λ
    ic_frames: int = 8  # T frames of the decoded estimate that the IC term looks at
    ic_latent_frames: int | None = None  # decode only the first k latent frames (memory); None: all
    caption_dropout: float = 0.0  # share of steps trained on the empty prompt (keeps guidance working)


@dataclass
class StepLosses:
    total: torch.Tensor
    flow_matching: torch.Tensor
    identity: torch.Tensor
    sigma: torch.Tensor
    bank_similarity: torch.Tensor  # (B·T,) nearest-bank similarity of the decoded frames (detached)


def add_robot_lora(
    transformer: torch.nn.Module, rank: int = 32, alpha: float | None = None
) -> list[torch.nn.Parameter]:
    """Freeze the expert and add the LoRA; returns the trainable (float32) LoRA parameters."""
    from peft import LoraConfig

    transformer.requires_grad_(False)
    transformer.add_adapter(
        LoraConfig(r=rank, lora_alpha=alpha or rank, init_lora_weights=True, target_modules=list(LORA_TARGETS))
    )
    params = [p for n, p in transformer.named_parameters() if "lora_" in n]
    for p in params:
        p.data = p.data.float()  # train the adapter in full precision over a bf16 base
        p.requires_grad_(True)
    return params


class LowNoiseStep:
    """Computes the step's losses; the caller owns the optimiser (and accelerate's wrapping)."""

    def __init__(self, pipe, encoder: ImageEncoder, bank: torch.Tensor, settings: StepSettings | None = None,
                 schedule: FlowSchedule | None = None):  # fmt: skip
        self.pipe, self.encoder, self.bank = pipe, encoder, bank
        self.settings = settings or StepSettings()
        self.schedule = schedule or FlowSchedule()
        self.vae = pipe.vae.requires_grad_(False).eval()
        z = self.vae.config.z_dim
        self.latents_mean = torch.tensor(self.vae.config.latents_mean).view(1, z, 1, 1, 1)
        self.latents_inv_std = 1.0 / torch.tensor(self.vae.config.latents_std).view(1, z, 1, 1, 1)

    def _normalize(self, z: torch.Tensor) -> torch.Tensor:
        return (z - self.latents_mean.to(z)) * self.latents_inv_std.to(z)

    def _denormalize(self, z: torch.Tensor) -> torch.Tensor:
        return z / self.latents_inv_std.to(z) + self.latents_mean.to(z)

    @torch.no_grad()
    def encode(self, video: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 3, F, H, W) in [-1, 1] → normalised clean latents and the I2V condition (mask + first frame)."""
        from diffusers.pipelines.wan.pipeline_wan_i2v import retrieve_latents

        vae_in = video.to(self.vae.dtype)
        z0 = self._normalize(retrieve_latents(self.vae.encode(vae_in), sample_mode="argmax").float())
        _, _, frames, height, width = video.shape
        conditions = [
            self.pipe.prepare_latents(
                clip[:, 0][None], 1, self.vae.config.z_dim, height, width, frames, torch.float32, video.device,
                latents=z0[i : i + 1],
            )[1]
            for i, clip in enumerate(video)
        ]  # fmt: skip
        return z0, torch.cat(conditions)

    def decode(self, latents: torch.Tensor) -> torch.Tensor:
        """Normalised latents → frames (B, 3, F, H, W) in [0, 1], differentiable."""
        k = self.settings.ic_latent_frames
        if k is not None:
            latents = latents[:, :, :k]  # the VAE is causal: the first k latents decode the first 4(k−1)+1 frames
        frames = self.vae.decode(self._denormalize(latents).to(self.vae.dtype), return_dict=False)[0]
        return ((frames.float() + 1) / 2).clamp(0, 1)

    def subsample(self, frames: torch.Tensor) -> torch.Tensor:
        """T evenly spaced frames of each clip → (B·T, 3, H, W)."""
        count = frames.shape[2]
        t = torch.linspace(0, count - 1, min(self.settings.ic_frames, count)).round().long().to(frames.device)
        return frames[:, :, t].transpose(1, 2).flatten(0, 1)

    def losses(self, transformer, video: torch.Tensor, prompt_embeds: torch.Tensor, margin: float,
               generator: torch.Generator | None = None) -> StepLosses:  # fmt: skip
        z0, condition = self.encode(video)
        noise = torch.randn(z0.shape, generator=generator, device="cpu").to(z0)
        sigma = self.schedule.sample(len(z0), generator=generator).to(z0.device)
        x_t = noisy(z0, noise, sigma)
        dtype = next(p for p in transformer.parameters() if not p.requires_grad).dtype
        v_hat = transformer(
            hidden_states=torch.cat([x_t, condition], dim=1).to(dtype),
            timestep=model_timestep(sigma).to(dtype),
            encoder_hidden_states=prompt_embeds.to(dtype),
            return_dict=False,
        )[0].float()
        fm = torch.nn.functional.mse_loss(v_hat, velocity_target(z0, noise))
        features = self.encoder(self.subsample(self.decode(clean_estimate(x_t, v_hat, sigma))))
        bank = self.bank.to(features)
        ic = identity_consistency_loss(features, bank, margin)
        total = fm + self.settings.ic_weight * ic
        return StepLosses(total, fm, ic, sigma, nearest_bank_similarity(features.detach(), bank))
