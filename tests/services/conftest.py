from __future__ import annotations

import pytest

from services.dataset import DatasetStore
from workers.artifacts import ArtifactStore


@pytest.fixture
def stores(tmp_path):
    """An artifact store and a dataset store in a fresh folder."""
    return ArtifactStore(str(tmp_path / "artifacts")), DatasetStore(tmp_path / "dataset")
