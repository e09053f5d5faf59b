from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def small_camera(go2):
    """The canonical view at half size: every generation test's camera."""
    return go2.canonical_camera.scaled(0.5)
