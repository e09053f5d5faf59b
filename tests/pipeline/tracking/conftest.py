from __future__ import annotations

import os

import numpy as np
import pytest

from pipeline.motion import Motion

os.environ.setdefault("WARP_CACHE_PATH", os.path.expanduser("~/.cache/unimo/warp"))


@pytest.fixture(scope="session")
def standing(go2) -> Motion:
    return Motion(np.repeat(go2.default_state()[None], 60, axis=0), 50.0, name="stand")
