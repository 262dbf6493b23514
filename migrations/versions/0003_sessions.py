"""Fitting sessions, their per-joint metrics and sample stream; audit events → sessions (issue 5).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-14
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "fitting_sessions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("patient_id", sa.Integer(), nullable=True),
        sa.Column("patient", sa.String(length=64), nullable=True),
        sa.Column("operator", sa.String(length=200), nullable=False),
        sa.Column("strategy", sa.String(length=16), nullable=False),
        sa.Column("target_n", sa.Float(), nullable=False),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("limits", sa.JSON(), nullable=False),
        sa.Column("board_kind", sa.String(length=32), nullable=True),
        sa.Column("board_id", sa.String(length=64), nullable=True),
        sa.Column("training", sa.Boolean(), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("ended_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("outcome", sa.String(length=16), nullable=True),
        sa.Column("fit_time_s", sa.Float(), nullable=True),
        sa.Column("sample_count", sa.Integer(), nullable=False),
        sa.Column("loop_t0_s", sa.Float(), nullable=False),
        sa.CheckConstraint(
            "outcome IS NULL OR outcome IN ('fitted', 'retracted', 'aborted', 'fault', "
            "'interrupted')",
            name=op.f("ck_fitting_sessions_outcome"),
        ),
        sa.ForeignKeyConstraint(
            ["patient_id"],
            ["patients.id"],
            name=op.f("fk_fitting_sessions_patient_id_patients"),
            ondelete="SET NULL",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_fitting_sessions")),
    )
    op.create_index("ix_fitting_sessions_patient_id", "fitting_sessions", ["patient_id"])
    op.create_index("ix_fitting_sessions_patient", "fitting_sessions", ["patient"])
    op.create_index("ix_fitting_sessions_started_at", "fitting_sessions", ["started_at"])
    op.create_index("ix_fitting_sessions_outcome", "fitting_sessions", ["outcome"])
    op.create_table(
        "joint_metrics",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("session_id", sa.Integer(), nullable=False),
        sa.Column("joint", sa.Integer(), nullable=False),
        sa.Column("move_start_s", sa.Float(), nullable=True),
        sa.Column("end_s", sa.Float(), nullable=True),
        sa.Column("contacted", sa.Boolean(), nullable=False),
        sa.Column("contact_s", sa.Float(), nullable=True),
        sa.Column("time_to_contact_s", sa.Float(), nullable=True),
        sa.Column("steady_start_s", sa.Float(), nullable=True),
        sa.Column("settling_time_s", sa.Float(), nullable=True),
        sa.Column("rmse_n", sa.Float(), nullable=True),
        sa.Column("rmse_contact_n", sa.Float(), nullable=True),
        sa.Column("f_ss_n", sa.Float(), nullable=True),
        sa.Column("f_max_n", sa.Float(), nullable=True),
        sa.Column("overshoot_pct", sa.Float(), nullable=True),
        sa.Column("peak_n", sa.Float(), nullable=True),
        sa.Column("fit_time_s", sa.Float(), nullable=True),
        sa.Column("steady_window_s", sa.Float(), nullable=True),
        sa.CheckConstraint("joint >= 1 AND joint <= 4", name=op.f("ck_joint_metrics_joint")),
        sa.ForeignKeyConstraint(
            ["session_id"],
            ["fitting_sessions.id"],
            name=op.f("fk_joint_metrics_session_id_fitting_sessions"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_joint_metrics")),
    )
    op.create_index(
        "uq_joint_metrics_session_id_joint", "joint_metrics", ["session_id", "joint"], unique=True
    )
    op.create_table(
        "sample_chunks",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("session_id", sa.Integer(), nullable=False),
        sa.Column("first_n", sa.BigInteger(), nullable=False),
        sa.Column("count", sa.Integer(), nullable=False),
        sa.Column("t_first_s", sa.Float(), nullable=False),
        sa.Column("t_last_s", sa.Float(), nullable=False),
        sa.Column("layout", sa.Integer(), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
        sa.ForeignKeyConstraint(
            ["session_id"],
            ["fitting_sessions.id"],
            name=op.f("fk_sample_chunks_session_id_fitting_sessions"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_sample_chunks")),
    )
    op.create_index(
        "ix_sample_chunks_session_id_first_n", "sample_chunks", ["session_id", "first_n"]
    )
    with op.batch_alter_table("audit_events") as batch:
        batch.create_foreign_key(
            "fk_audit_events_session_id_fitting_sessions",
            "fitting_sessions",
            ["session_id"],
            ["id"],
            ondelete="SET NULL",
        )


def downgrade() -> None:
    with op.batch_alter_table("audit_events") as batch:
        batch.drop_constraint("fk_audit_events_session_id_fitting_sessions", type_="foreignkey")
    op.drop_index("ix_sample_chunks_session_id_first_n", table_name="sample_chunks")
    op.drop_table("sample_chunks")
    op.drop_index("uq_joint_metrics_session_id_joint", table_name="joint_metrics")
    op.drop_table("joint_metrics")
    op.drop_index("ix_fitting_sessions_outcome", table_name="fitting_sessions")
    op.drop_index("ix_fitting_sessions_started_at", table_name="fitting_sessions")
    op.drop_index("ix_fitting_sessions_patient", table_name="fitting_sessions")
    op.drop_index("ix_fitting_sessions_patient_id", table_name="fitting_sessions")
    op.drop_table("fitting_sessions")
