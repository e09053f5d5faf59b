"""Migrations: a record made before secrets were refused loses them on upgrade; one made before the alignment
gate gets its settings (SQLite and PostgreSQL)."""

from __future__ import annotations

import json
import uuid

import pytest
from sqlalchemy import create_engine, text

from services.db import migrate
from tests.conftest import PG_ADMIN_URL


@pytest.fixture(params=["sqlite", "postgresql"])
def empty_url(request, tmp_path):
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'old.db'}"
        return
    name = f"unimo_migrate_{uuid.uuid4().hex[:8]}"
    admin = create_engine(PG_ADMIN_URL, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    yield PG_ADMIN_URL.rsplit("/", 1)[0] + f"/{name}"
    with admin.connect() as conn:
        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    admin.dispose()


def test_upgrading_scrubs_secrets_from_stored_batch_settings(empty_url):
    migrate(empty_url, "0002")
    leaky = {
        "seed": 3,
        "stages": {"screening": {"vlm": {"base_url": "http://vlm", "model": "m", "api_key": "sk-live-123"}}},
        "gates": {"secret_sauce": 1},
    }
    engine = create_engine(empty_url)
    with engine.begin() as conn:
        conn.execute(
            text("INSERT INTO batches (name, created_at, settings, candidates_per_prompt) VALUES ('old', :t, :s, 1)"),
            {"t": "2026-01-01 00:00:00+00:00", "s": json.dumps(leaky)},
        )
    migrate(empty_url, "0003")
    with engine.connect() as conn:
        stored = conn.execute(text("SELECT settings FROM batches")).scalar_one()
    engine.dispose()
    stored = json.loads(stored) if isinstance(stored, str) else stored
    assert "sk-live-123" not in json.dumps(stored)
    assert stored == {
        "seed": 3,
        "stages": {"screening": {"vlm": {"base_url": "http://vlm", "model": "m"}}},
        "gates": {},
    }


def test_batches_recorded_before_the_alignment_gate_get_its_resolved_settings(empty_url):
    from alembic import command

    from services.db import alembic_config

    migrate(empty_url, "0004")
    recorded = {"seed": 0, "stages": {"tracking": {"device": "auto"}}}
    engine = create_engine(empty_url)
    with engine.begin() as conn:
        conn.execute(
            text("INSERT INTO batches (name, created_at, settings, candidates_per_prompt) VALUES ('old', :t, :s, 1)"),
            {"t": "2026-01-01 00:00:00+00:00", "s": json.dumps(recorded)},
        )

    def stored() -> dict:
        with engine.connect() as conn:
            value = conn.execute(text("SELECT settings FROM batches")).scalar_one()
        return json.loads(value) if isinstance(value, str) else value

    migrate(empty_url)
    assert stored()["stages"] == {
        "tracking": {"device": "auto"},
        "alignment_gate": {"recogniser": "default", "judge_counts": False, "vlm": None},
    }
    command.downgrade(alembic_config(empty_url), "0004")
    assert stored() == recorded
    engine.dispose()


def test_the_migrations_build_exactly_the_schema_of_the_models(empty_url):
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    from services.models import Base

    migrate(empty_url)
    engine = create_engine(empty_url)
    with engine.connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []
    engine.dispose()
