from __future__ import annotations

import io
import os

import numpy as np
import pytest

from pipeline.motion import Motion
from pipeline.motion.formats.native import write_native
from workers.artifacts import ArtifactStore
from workers.contract import StageContext

os.environ.setdefault("WARP_CACHE_PATH", os.path.expanduser("~/.cache/unimo/warp"))


@pytest.fixture
def store(tmp_path) -> ArtifactStore:
    return ArtifactStore(str(tmp_path / "artifacts"))


@pytest.fixture
def context(store):
    """Make a StageContext for motion ``motion_id`` with ``inputs`` already in the store."""

    def make(stage: str, motion_id: int = 1, inputs: dict[str, str] | None = None, **settings) -> StageContext:
        return StageContext(
            motion_id=motion_id,
            batch_id=1,
            stage=stage,
            attempt=1,
            prompt="sit down",
            prompt_details={},
            settings=settings,
            inputs=inputs or {},
            artifacts_url=store.url,
            output_prefix=f"m{motion_id:08d}/{stage}/1",
        )

    return make


@pytest.fixture
def motion_key(go2, store):
    def put(motion_id: int, frames: int = 40) -> str:
        states = np.repeat(go2.default_state()[None], frames, axis=0)
        buffer = io.BytesIO()
        write_native(Motion(states, 50.0, name="stand"), buffer, go2.description.joints)
        return store.put_bytes(f"m{motion_id:08d}/extracting/1/motion.npz", buffer.getvalue())

    return put
