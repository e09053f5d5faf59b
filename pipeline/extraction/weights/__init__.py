"""The built-in keypoint model's weights: trained by pipeline.extraction.keypoints on its own renders (recipe in
the README, "Extraction"), float16 on disk. Where they are is known without loading the model's code, so the
control plane and the stage contract name them without torch."""

from pathlib import Path

DEFAULT_CHECKPOINT = Path(__file__).parent / "go2_keypoints.pt"
