from __future__ import annotations

import numpy as np
import pytest

from pipeline.motion import Motion


@pytest.fixture(scope="session")
def standing(go2) -> Motion:
    return Motion(np.repeat(go2.default_state()[None], 60, axis=0), 50.0, name="stand")
