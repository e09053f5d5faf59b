"""Named partial batch settings, applied under what a batch gives itself.

- ``quick``: a smoke test that runs end to end in minutes on 2 CPU cores (CI, the README's first command):
  half-resolution video, a shorter fit, a tracking budget of a few iterations.
- ``cpu``: full video and fit, tracking sized for a CPU (8 envs, 20 iterations); ``unimo run`` picks it
  where there is no GPU. The stage defaults themselves are the paper's GPU budget (4,096 envs, 3,000
  iterations).
"""

from __future__ import annotations

from typing import Any, Literal

from services.batch_settings import merge

PresetName = Literal["quick", "cpu"]

PRESETS: dict[str, dict[str, Any]] = {
    "quick": {
        "stages": {
            "generating": {"resolution_scale": 0.5},
            "extracting": {"fit": {"iterations": 12, "contact_iterations": 8}},
            "tracking": {"env": {"envs_per_motion": 4}, "train": {"max_iterations": 2, "eval_interval": 2}},
        }
    },
    "cpu": {"stages": {"tracking": {"device": "cpu", "env": {"envs_per_motion": 8}, "train": {"max_iterations": 20}}}},
}


def with_preset(name: PresetName | None, settings: dict[str, Any]) -> dict[str, Any]:
    """The batch's own settings on top of the preset's."""
    if name is None:
        return settings
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; presets are {sorted(PRESETS)}")
    return merge(PRESETS[name], settings)
