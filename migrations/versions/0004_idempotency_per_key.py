"""idempotency keys belong to the API key that used them, and remember the request they answered

Revision ID: 0004
Revises: 0003
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

# 0001 left the unique constraint on idempotency_key unnamed: PostgreSQL named it; SQLite gets a name here.
_NAMING = {"uq": "uq_%(table_name)s_%(column_0_name)s"}


def _old_constraint() -> str:
    return "batches_idempotency_key_key" if op.get_bind().dialect.name == "postgresql" else "uq_batches_idempotency_key"


def upgrade() -> None:
    with op.batch_alter_table("batches", naming_convention=_NAMING) as batch_op:
        batch_op.add_column(sa.Column("request_digest", sa.String(length=64), nullable=True))
        batch_op.drop_constraint(_old_constraint(), type_="unique")
        batch_op.create_unique_constraint("uq_batches_submitter_idempotency", ["submitted_by", "idempotency_key"])


def downgrade() -> None:
    with op.batch_alter_table("batches", naming_convention=_NAMING) as batch_op:
        batch_op.drop_constraint("uq_batches_submitter_idempotency", type_="unique")
        batch_op.create_unique_constraint(_old_constraint(), ["idempotency_key"])
        batch_op.drop_column("request_digest")
