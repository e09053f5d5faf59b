"""Where a stage runs: ``auto`` means the GPU when the worker has one, else the CPU.

Settings carry the choice as written ("auto", "cpu", "cuda", "cuda:1"), so a batch records what it asked
for; the try records the device it got.
"""

from __future__ import annotations

DEVICE_CHOICES = "auto, cpu or cuda[:N]"


def check_device(name: str) -> str:
    if name not in ("auto", "cpu", "cuda") and not (name.startswith("cuda:") and name[5:].isdigit()):
        raise ValueError(f"device must be {DEVICE_CHOICES}, not {name!r}")
    return name


def resolve_device(name: str) -> str:
    import torch

    check_device(name)
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return name
