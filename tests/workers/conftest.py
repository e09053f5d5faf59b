from __future__ import annotations

import io

import numpy as np
import pytest
from pydantic import TypeAdapter

from pipeline.gates.thresholds import GateThresholds
from pipeline.motion import Motion
from pipeline.motion.formats.native import write_native
from pipeline.prompts.proposal import Proposal
from workers.artifacts import ArtifactStore
from workers.contract import StageContext
from workers.deployment import Deployment
from workers.stage_specs import PRODUCT_STAGES


@pytest.fixture
def store(tmp_path) -> ArtifactStore:
    return ArtifactStore(str(tmp_path / "artifacts"))


@pytest.fixture
def context(store):
    """A StageContext for motion ``motion_id`` of the product's stage ``stage``, with ``inputs`` already in the
    store and ``settings`` (nested dicts, as a batch records them) parsed into the stage's settings type."""
    specs = {s.stage: s for s in PRODUCT_STAGES}

    def make(
        stage: str,
        motion_id: int = 1,
        inputs: dict[str, str] | None = None,
        gates: dict | None = None,
        deployment: Deployment | None = None,
        seed: int = 0,
        prompt: str = "sit down",
        **settings,
    ) -> StageContext:
        spec = specs[stage]
        return StageContext(
            motion_id=motion_id,
            batch_id=1,
            stage=stage,
            attempt=1,
            proposal=Proposal.written(prompt),
            settings=TypeAdapter(spec.settings).validate_python(settings),
            inputs=inputs or {},
            artifacts_url=store.url,
            output_prefix=f"m{motion_id:08d}/{stage}/1",
            makes=spec.makes,
            seed=seed,
            gates=GateThresholds(**(gates or {})),
            deployment=deployment or Deployment(),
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
