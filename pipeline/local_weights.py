"""Pretrained models from a local directory only: weights are never downloaded (tests pass a module)."""

from __future__ import annotations

from pathlib import Path

import torch


def load_local(weights: str | Path | torch.nn.Module, class_name: str, what: str) -> torch.nn.Module:
    """``weights`` as given if it is a module, else transformers' ``class_name`` from that directory."""
    if isinstance(weights, torch.nn.Module):
        return weights
    if not Path(weights).is_dir():
        raise FileNotFoundError(f"no {what} weights at {weights} (a local directory; nothing is downloaded)")
    import transformers

    return getattr(transformers, class_name).from_pretrained(str(weights), local_files_only=True)
