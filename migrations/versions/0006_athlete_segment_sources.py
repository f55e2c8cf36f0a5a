"""athlete: where measured segment values came from

`segment_sources` holds, per segment, the method and data a measured override came from
(segment lengths from a marker recording: recording, markers, spread); existing athletes get
an empty one.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-18
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # the server default fills the existing rows; the model sets the value on insert
    with op.batch_alter_table("athlete", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("segment_sources", sa.JSON(), nullable=False, server_default=sa.text("'{}'"))
        )
    with op.batch_alter_table("athlete", schema=None) as batch_op:
        batch_op.alter_column("segment_sources", server_default=None)


def downgrade() -> None:
    with op.batch_alter_table("athlete", schema=None) as batch_op:
        batch_op.drop_column("segment_sources")
