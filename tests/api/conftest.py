from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from services import apikeys
from services.container import Services
from services.dataset import DatasetStore
from services.settings import Settings
from workers.artifacts import ArtifactStore


@pytest.fixture
def services(db, tmp_path):
    settings = Settings(home=tmp_path, max_prompts_per_batch=100, max_prompt_chars=200, max_request_bytes=50_000)
    return Services(settings, db, ArtifactStore(str(tmp_path / "artifacts")), DatasetStore(tmp_path / "dataset"))


@pytest.fixture
def client(services):
    with TestClient(create_app(services)) as c:
        yield c


@pytest.fixture
def token(services):
    with services.db.session() as s:
        return apikeys.create_key(s, "tests")[1]


@pytest.fixture
def auth(token):
    return {"Authorization": f"Bearer {token}"}
