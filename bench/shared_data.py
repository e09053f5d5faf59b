"""Where the bench scripts find the shared, read-only material: ``../shared`` beside the checkout, or the folder
``UNIMO_SHARED`` names (as the tests read it), e.g. a copy carried to the GPU machine."""

from __future__ import annotations

import os
from pathlib import Path

SHARED = Path(os.environ.get("UNIMO_SHARED", Path(__file__).resolve().parents[1].parent / "shared"))
MOCAP = SHARED / "data" / "ai4animation_go2"  # dog mocap retargeted to the Go2: evaluation only, never trained on
