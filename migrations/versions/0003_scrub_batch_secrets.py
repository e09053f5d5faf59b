"""batch settings never hold secrets: remove credential-like keys stored before they were refused

Revision ID: 0003
Revises: 0002
"""

from __future__ import annotations

import json

import sqlalchemy as sa
from alembic import op

from services.secret_keys import scrubbed

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    bind = op.get_bind()
    batches = sa.table("batches", sa.column("id", sa.BigInteger), sa.column("settings", sa.JSON))
    for batch_id, settings in bind.execute(sa.select(batches.c.id, batches.c.settings)).all():
        data = json.loads(settings) if isinstance(settings, str) else settings
        clean = scrubbed(data)
        if clean != data:
            bind.execute(sa.update(batches).where(batches.c.id == batch_id).values(settings=clean))


def downgrade() -> None:
    """Removed secrets are gone for good."""
