"""the alignment gate joins the lifecycle: batches recorded before it get its resolved settings, so that every
batch's record still shows what all of its stages run with (motion states are strings: no schema change)

Revision ID: 0005
Revises: 0004
"""

from __future__ import annotations

import json

import sqlalchemy as sa
from alembic import op

from services.batch_settings import StageSettings

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None

STAGE = "alignment_gate"


def _batches() -> sa.TableClause:
    return sa.table("batches", sa.column("id", sa.BigInteger), sa.column("settings", sa.JSON))


def _rewrite(change) -> None:
    bind = op.get_bind()
    batches = _batches()
    for batch_id, settings in bind.execute(sa.select(batches.c.id, batches.c.settings)).all():
        data = json.loads(settings) if isinstance(settings, str) else settings
        if isinstance(data, dict) and isinstance(data.get("stages"), dict):
            changed = change(data)
            if changed is not None:
                bind.execute(sa.update(batches).where(batches.c.id == batch_id).values(settings=changed))


def upgrade() -> None:
    defaults = StageSettings().model_dump(mode="json")[STAGE]

    def add(data: dict) -> dict | None:
        if STAGE in data["stages"]:
            return None
        return {**data, "stages": {**data["stages"], STAGE: defaults}}

    _rewrite(add)


def downgrade() -> None:
    def remove(data: dict) -> dict | None:
        if STAGE not in data["stages"]:
            return None
        return {**data, "stages": {k: v for k, v in data["stages"].items() if k != STAGE}}

    _rewrite(remove)
