"""recording: the same bytes are a duplicate within a trial, not across the team

A goniometer calibration or neutral file is shared by the trials of a session; the raw file
stays stored once per content (content-addressed), each trial's recording references it.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-17
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("recording", schema=None) as batch_op:
        batch_op.drop_constraint("uq_recording_team_sha256", type_="unique")
        batch_op.create_unique_constraint("uq_recording_trial_sha256", ["trial_id", "sha256"])


def downgrade() -> None:
    with op.batch_alter_table("recording", schema=None) as batch_op:
        batch_op.drop_constraint("uq_recording_trial_sha256", type_="unique")
        batch_op.create_unique_constraint("uq_recording_team_sha256", ["team_id", "sha256"])
