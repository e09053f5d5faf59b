"""Adaptive start-time sampling (BeyondMimic): episodes start more often just before where they fail.

Each motion's time is split into bins; a failure in a bin raises that bin's failure estimate (an
exponential moving average). Start bins are drawn from the estimate smoothed towards earlier bins,
mixed with a uniform share so that every part of the motion keeps being practised. Across motions (the
universal tracker, GMT's adaptive sampling), a motion is drawn by its bins' mean failure estimate, with the
same uniform share.
"""

from __future__ import annotations

import torch


class AdaptiveSampler:
    def __init__(
        self,
        lengths: torch.Tensor,
        frames_per_bin: int,
        uniform_share: float,
        decay: float,
        lookahead: int = 3,
        falloff: float = 0.8,
    ):
        self.device = lengths.device
        self.lengths = lengths
        self.frames_per_bin = max(1, frames_per_bin)
        self.bins = ((lengths + self.frames_per_bin - 1) // self.frames_per_bin).clamp_min(1)
        self.max_bins = int(self.bins.max())
        self.valid = torch.arange(self.max_bins, device=self.device)[None] < self.bins[:, None]  # (M, nb)
        self.failures = torch.zeros(len(lengths), self.max_bins, device=self.device)
        self.uniform_share, self.decay = uniform_share, decay
        self.kernel = falloff ** torch.arange(lookahead, device=self.device, dtype=torch.float32)

    def record(
        self, motion: torch.Tensor, frame: torch.Tensor, failed: torch.Tensor, ended: torch.Tensor | None = None
    ) -> None:
        """Episodes of ``motion`` ending at ``frame``; ``failed`` marks terminations (not time-outs).
        With ``ended``, only those entries count (a mask, so that no host round trip picks them out)."""
        ended = torch.ones_like(failed) if ended is None else ended
        # Accumulated into flat (motion, bin) cells with index_add_: no sort, no host sync (CUDA-graph safe).
        cell = motion * self.max_bins + (frame // self.frames_per_bin).clamp(max=self.max_bins - 1)
        flat = torch.zeros(self.failures.numel(), device=self.device)
        hits = flat.index_add(0, cell, (failed & ended).float()).view_as(self.failures)
        seen = flat.index_add(0, cell, ended.float()).view_as(self.failures)
        rate = hits / seen.clamp_min(1)
        # In place: a captured step reads this very buffer.
        self.failures.copy_(torch.where(seen > 0, (1 - self.decay) * self.failures + self.decay * rate, self.failures))

    def probabilities(self) -> torch.Tensor:
        """(M, max_bins) start-bin probabilities per motion."""
        padded = torch.nn.functional.pad(self.failures, (0, len(self.kernel) - 1))
        smoothed = padded.unfold(1, len(self.kernel), 1) @ self.kernel  # bin b looks ahead to b..b+k
        smoothed = smoothed * self.valid
        total = smoothed.sum(1, keepdim=True)
        focus = torch.where(total > 0, smoothed / total.clamp_min(1e-12), self.valid / self.bins[:, None])
        uniform = self.valid / self.bins[:, None]
        return self.uniform_share * uniform + (1 - self.uniform_share) * focus

    def sample(self, motion: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """Start frames for envs tracking ``motion``."""
        # Inverse-CDF draw rather than torch.multinomial: same work on CPU and GPU, and capturable.
        cdf = self.probabilities()[motion].cumsum(1)
        u = torch.rand(len(motion), 1, device=self.device, generator=generator) * cdf[:, -1:]
        bins = torch.searchsorted(cdf, u, right=True).squeeze(1).clamp(max=self.max_bins - 1)
        offset = torch.rand(len(motion), device=self.device, generator=generator) * self.frames_per_bin
        frame = bins * self.frames_per_bin + offset.long()
        return torch.minimum(frame, self.lengths[motion] - 2).clamp_min(0)

    def motion_probabilities(self) -> torch.Tensor:
        """(M,) how often an episode tracks each motion: by the mean failure estimate over its bins."""
        failing = (self.failures * self.valid).sum(1) / self.bins
        total = failing.sum()
        uniform = torch.full_like(failing, 1.0 / len(failing))
        focus = torch.where(total > 0, failing / total.clamp_min(1e-12), uniform)
        return self.uniform_share * uniform + (1 - self.uniform_share) * focus

    def sample_motions(self, count: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """(count,) motions for new episodes (inverse CDF, capturable like ``sample``)."""
        cdf = self.motion_probabilities().cumsum(0)
        u = torch.rand(count, device=self.device, generator=generator) * cdf[-1]
        return torch.searchsorted(cdf, u, right=True).clamp(max=len(cdf) - 1)
