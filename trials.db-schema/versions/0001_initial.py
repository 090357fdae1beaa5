"""Initial schema: runs, trials, metrics, transitions, predictions, trajectories.

Revision ID: pedictl_0001
Revises:
Create Date: 2025-01-01

Written by hand to match pedictl/store/writer.py; tests/test_store.py checks that the migrated
database equals the models (Alembic's compare_metadata) and trials.db-schema/schema.sql.
Constraint names are spelled out so that this revision never depends on the models' code.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "pedictl_0001"
down_revision: str | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# Frozen copies of the enum values at this revision (not imported from pedictl.records).
_OUTCOMES = ("success", "failure", "truncated", "error")
_RUN_STATUSES = ("running", "completed", "interrupted", "failed")


def _fk_trial(table: str) -> sa.ForeignKeyConstraint:
    return sa.ForeignKeyConstraint(
        ["trial_id"], ["trials.id"], name=f"fk_{table}_trial_id_trials", ondelete="CASCADE"
    )


def upgrade() -> None:
    op.create_table(
        "runs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("command", sa.Text(), nullable=False),
        sa.Column("case", sa.String(200), nullable=False),
        sa.Column("backend", sa.String(50), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column("n_trials", sa.Integer(), nullable=False),
        sa.Column("config", sa.JSON(), nullable=False),
        sa.Column("config_hash", sa.String(64), nullable=False),
        sa.Column("versions", sa.JSON(), nullable=False),
        sa.Column("git_commit", sa.String(64), nullable=True),
        sa.Column("host", sa.String(255), nullable=False),
        sa.Column("started_at", sa.Float(), nullable=False),
        sa.Column("ended_at", sa.Float(), nullable=True),
        sa.Column(
            "status",
            sa.Enum(*_RUN_STATUSES, name="run_status", native_enum=False,
                    create_constraint=True, length=16),
            nullable=False,
        ),
        sa.PrimaryKeyConstraint("id", name="pk_runs"),
    )
    op.create_table(
        "trials",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("case", sa.String(200), nullable=False),
        sa.Column("backend", sa.String(50), nullable=False),
        sa.Column("idx", sa.Integer(), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column(
            "outcome",
            sa.Enum(*_OUTCOMES, name="outcome", native_enum=False,
                    create_constraint=True, length=16),
            nullable=False,
        ),
        sa.Column("reason", sa.Text(), nullable=False),
        sa.Column("started_at", sa.Float(), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=False),
        sa.Column("sim_time_s", sa.Float(), nullable=False),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("n_ticks", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_trials"),
        sa.UniqueConstraint("run_id", "idx", name="uq_trials_run_id_idx"),
        sa.ForeignKeyConstraint(["run_id"], ["runs.id"], name="fk_trials_run_id_runs",
                                ondelete="CASCADE"),
    )
    op.create_index("ix_trials_case_backend_outcome", "trials", ["case", "backend", "outcome"])
    op.create_table(
        "metrics",
        sa.Column("trial_id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("value", sa.Float(), nullable=True),
        _fk_trial("metrics"),
        sa.PrimaryKeyConstraint("trial_id", "name", name="pk_metrics"),
    )
    op.create_index("ix_metrics_name", "metrics", ["name"])
    op.create_table(
        "transitions",
        sa.Column("trial_id", sa.Integer(), nullable=False),
        sa.Column("seq", sa.Integer(), nullable=False),
        sa.Column("t_s", sa.Float(), nullable=False),
        sa.Column("src", sa.String(100), nullable=False),
        sa.Column("dst", sa.String(100), nullable=False),
        sa.Column("guard", sa.String(100), nullable=False),
        sa.Column("state", sa.JSON(), nullable=False),
        _fk_trial("transitions"),
        sa.PrimaryKeyConstraint("trial_id", "seq", name="pk_transitions"),
    )
    op.create_table(
        "predictions",
        sa.Column("trial_id", sa.Integer(), nullable=False),
        sa.Column("seq", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("t_s", sa.Float(), nullable=False),
        sa.Column("quantity", sa.String(200), nullable=False),
        sa.Column("unit", sa.String(50), nullable=False),
        sa.Column("predicted", sa.Float(), nullable=True),
        sa.Column("actual", sa.Float(), nullable=True),
        _fk_trial("predictions"),
        sa.PrimaryKeyConstraint("trial_id", "seq", name="pk_predictions"),
    )
    op.create_table(
        "trajectories",
        sa.Column("trial_id", sa.Integer(), nullable=False),
        sa.Column("codec", sa.String(32), nullable=False),
        sa.Column("n_ticks", sa.Integer(), nullable=False),
        sa.Column("channels", sa.JSON(), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
        _fk_trial("trajectories"),
        sa.PrimaryKeyConstraint("trial_id", name="pk_trajectories"),
    )


def downgrade() -> None:
    for table in ("trajectories", "predictions", "transitions", "metrics"):
        op.drop_table(table)
    op.drop_index("ix_trials_case_backend_outcome", table_name="trials")
    op.drop_table("trials")
    op.drop_table("runs")
