"""Fuzz every operation of the API, on SQLite and on PostgreSQL: from its own OpenAPI document (schemathesis),
and with hostile values an attacker would send (lone surrogates, NUL, NaN/Infinity, deep nesting, huge
numbers) wherever a body or a query takes a value. Never a 5xx."""

from __future__ import annotations

import atexit
import json
import tempfile
import uuid
from pathlib import Path

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis.checks import not_a_server_error
from sqlalchemy import create_engine, text

from api.app import create_app
from services import apikeys
from services.container import Services
from services.dataset import DatasetStore
from services.db import Database
from services.settings import Settings
from tests.conftest import PG_ADMIN_URL
from tests.seed import seed_batch
from workers.artifacts import ArtifactStore


def _fresh_database(dialect: str, home: Path) -> str:
    if dialect == "sqlite":
        return f"sqlite:///{home / 'unimo.db'}"
    name = f"unimo_fuzz_{uuid.uuid4().hex[:8]}"
    admin = create_engine(PG_ADMIN_URL, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))

    def drop() -> None:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))

    atexit.register(drop)
    return PG_ADMIN_URL.rsplit("/", 1)[0] + f"/{name}"


def _app_with_data(dialect: str):
    # Built at import: schemathesis parametrizes from the app's schema at collection time.
    home = Path(tempfile.mkdtemp(prefix="unimo-fuzz-"))
    db = Database(_fresh_database(dialect, home))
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


APPS = {dialect: _app_with_data(dialect) for dialect in ("sqlite", "postgresql")}
SCHEMAS = {dialect: schemathesis.openapi.from_asgi("/openapi.json", app) for dialect, (app, _) in APPS.items()}


@pytest.fixture(params=sorted(APPS))
def fuzzed(request):
    return APPS[request.param]


def _call(case, dialect: str) -> None:
    case.call_and_validate(headers={"Authorization": f"Bearer {APPS[dialect][1]}"}, checks=[not_a_server_error])


@SCHEMAS["sqlite"].parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_operation_answers_with_a_server_error_on_sqlite(case):
    _call(case, "sqlite")


@SCHEMAS["postgresql"].parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_operation_answers_with_a_server_error_on_postgresql(case):
    _call(case, "postgresql")


HOSTILE_TEXT = ["\ud800", "a\x00b", "\udfff\ud800", "%00", "\\u0000", "../../etc/passwd", "x" * 5000]
HOSTILE_NUMBERS = ["NaN", "Infinity", "-Infinity", "1e999", "9" * 400, "-" + "9" * 30]


def _nested(depth: int) -> str:
    return '{"a": ' * depth + "1" + "}" * depth


hostile_json = st.one_of(
    st.sampled_from(HOSTILE_TEXT).map(json.dumps),
    st.sampled_from(HOSTILE_NUMBERS),
    st.integers(min_value=40, max_value=400).map(_nested),
    st.sampled_from(["[" * 300 + "]" * 300, "null", "true", "[]", "{}"]),
)
BODY_PATHS = [
    ("name",),
    ("prompts",),
    ("prompts", 0),
    ("prompts", 0, "text"),
    ("prompts", 0, "behaviours"),
    ("candidates_per_prompt",),
    ("propose",),
    ("preset",),
    ("settings",),
    ("settings", "seed"),
    ("settings", "robot"),
    ("settings", "gates", "reprojection_mean_max_px"),
    ("settings", "stages", "tracking", "env", "envs_per_motion"),
    ("settings", "stages", "generating", "wan"),
    ("settings", "stages", "screening", "vlm", "endpoint"),
]


def _body_with(path: tuple, raw: str) -> bytes:
    """A valid batch with the raw JSON ``raw`` put at ``path`` (built as text: NaN and surrogates stay)."""
    body: dict = {"prompts": [{"text": "sit"}], "settings": {"stages": {"tracking": {"env": {}}}}}
    marker = "__HOSTILE__"
    node = body
    for part in path[:-1]:
        if isinstance(part, int):
            node = node[part]
        else:
            node = node.setdefault(part, {})
            if not isinstance(node, dict | list):
                break
    if (isinstance(node, list) and isinstance(path[-1], int)) or isinstance(node, dict):
        node[path[-1]] = marker
    return json.dumps(body).replace(f'"{marker}"', raw).encode("utf-8", "surrogatepass")


@given(path=st.sampled_from(BODY_PATHS), raw=hostile_json)
@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
def test_hostile_values_in_a_batch_are_a_4xx(fuzzed, path, raw):
    app, token = fuzzed
    with TestClient(app, raise_server_exceptions=False) as client:
        r = client.post(
            "/api/v1/batches",
            content=_body_with(path, raw),
            headers={"Authorization": f"Bearer {token}", "Content-Type": "application/json"},
        )
    assert r.status_code < 500, (path, raw[:80], r.text[:300])


@given(
    route=st.sampled_from(["/api/v1/motions", "/api/v1/batches", "/api/v1/stats", "/api/v1/dataset"]),
    name=st.sampled_from(["batch_id", "cursor", "limit", "state", "stage"]),
    # As sent on the wire: a surrogate's bytes, NUL, invalid UTF-8, numbers beyond 64 bits.
    value=st.sampled_from(["%ED%A0%80", "%00", "a%00b", "%FF%FE", "..%2F..%2Fx", *HOSTILE_NUMBERS, "-1", str(2**64)]),
)
@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
def test_hostile_query_values_are_a_4xx(fuzzed, route, name, value):
    app, token = fuzzed
    with TestClient(app, raise_server_exceptions=False) as client:
        r = client.get(f"{route}?{name}={value}", headers={"Authorization": f"Bearer {token}"})
    assert r.status_code < 500, (route, name, value[:80], r.text[:300])
