"""stage runs carry their batch; indexes for the gate funnel's counts

Revision ID: 0002
Revises: 0001
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

import services.models

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("stage_runs") as batch_op:
        batch_op.add_column(sa.Column("batch_id", services.models.Id, nullable=True))
    op.execute("UPDATE stage_runs SET batch_id = (SELECT batch_id FROM motions WHERE motions.id = stage_runs.motion_id)")
    with op.batch_alter_table("stage_runs") as batch_op:
        batch_op.alter_column("batch_id", existing_type=services.models.Id, nullable=False)
        batch_op.create_foreign_key("fk_stage_runs_batch_id", "batches", ["batch_id"], ["id"], ondelete="CASCADE")
        batch_op.create_index("ix_stage_runs_stage_state", ["stage", "state", "attempt"])
        batch_op.create_index("ix_stage_runs_batch_stage_state", ["batch_id", "stage", "state", "attempt"])


def downgrade() -> None:
    with op.batch_alter_table("stage_runs") as batch_op:
        batch_op.drop_index("ix_stage_runs_batch_stage_state")
        batch_op.drop_index("ix_stage_runs_stage_state")
        batch_op.drop_constraint("fk_stage_runs_batch_id", type_="foreignkey")
        batch_op.drop_column("batch_id")
