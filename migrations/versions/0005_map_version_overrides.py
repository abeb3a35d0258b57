"""map versions record who forced a save past survey or coverage problems, and which

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-23 09:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("map_versions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("forced_by", sa.String(length=128), nullable=True))
        batch_op.add_column(sa.Column("overrides", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("map_versions", schema=None) as batch_op:
        batch_op.drop_column("overrides")
        batch_op.drop_column("forced_by")
