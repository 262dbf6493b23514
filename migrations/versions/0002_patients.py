"""Patients (issue 4: the fit names one; issue 5 adds the history around them).

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "patients",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("identifier", sa.String(length=64), nullable=False),
        sa.Column("identifier_key", sa.String(length=64), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("bed", sa.String(length=64), nullable=True),
        sa.Column("height_cm", sa.Float(), nullable=True),
        sa.Column("weight_kg", sa.Float(), nullable=True),
        sa.Column("notes", sa.String(length=4000), nullable=True),
        sa.Column("target_n", sa.Float(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("deleted_at", sa.DateTime(timezone=True), nullable=True),
        sa.CheckConstraint(
            "height_cm IS NULL OR (height_cm >= 50 AND height_cm <= 250)",
            name=op.f("ck_patients_height"),
        ),
        sa.CheckConstraint(
            "weight_kg IS NULL OR (weight_kg >= 10 AND weight_kg <= 400)",
            name=op.f("ck_patients_weight"),
        ),
        sa.CheckConstraint(
            "target_n IS NULL OR (target_n >= 3 AND target_n <= 8)",
            name=op.f("ck_patients_target"),
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_patients")),
        sa.UniqueConstraint("identifier_key", name=op.f("uq_patients_identifier_key")),
    )


def downgrade() -> None:
    op.drop_table("patients")
