"""Fuzz every operation of the API from its own OpenAPI document (schemathesis): never a 5xx."""

from __future__ import annotations

import tempfile
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error

from api.app import create_app
from services import apikeys
from services.container import Services
from services.dataset import DatasetStore
from services.db import Database
from services.settings import Settings
from tests.seed import seed_batch
from workers.artifacts import ArtifactStore


def _app_with_data():
    # Built at import: schemathesis parametrizes from the app's schema at collection time.
    home = Path(tempfile.mkdtemp(prefix="unimo-fuzz-"))
    db = Database(f"sqlite:///{home / 'unimo.db'}")
    services = Services(
        Settings(home=home, max_prompts_per_batch=50),
        db,
        ArtifactStore(str(home / "artifacts")),
        DatasetStore(home / "dataset"),
    )
    seed_batch(db, services.artifacts, n=8)
    with db.session() as s:
        token = apikeys.create_key(s, "fuzz")[1]
    return create_app(services), token


APP, TOKEN = _app_with_data()
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@schema.parametrize()
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_operation_answers_with_a_server_error(case):
    case.call_and_validate(headers={"Authorization": f"Bearer {TOKEN}"}, checks=[not_a_server_error])
