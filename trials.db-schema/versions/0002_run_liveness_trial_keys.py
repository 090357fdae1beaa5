"""Run liveness (pid, heartbeat) and trial identity (cell, config hash).

Revision ID: pedictl_0002
Revises: pedictl_0001
Create Date: 2026-12-16

- ``runs.pid`` / ``runs.heartbeat_at``: the process that writes a run and the last time
  [unix s] it showed it was alive, so that a run left ``running`` by a dead process is shown as
  ``abandoned`` instead of being trusted.
- ``trials.cell``: which cell of a campaign (case x overrides x backend) the trial belongs to
  (0 for a one-case run). ``trials.idx`` stays the trial's position in its run.
- ``trials.config_hash``: sha256 of everything that determines the trial except its seed and
  index (case, resolved parameters, backend, settings, object content). A trial's identity is
  (case, config_hash, seed, idx); rows written before this revision get their run's hash.

Only ADD COLUMN and CREATE INDEX: no table is recreated, so no ON DELETE CASCADE can fire
(SQLite's DROP TABLE of a batch migration would delete every child row).
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "pedictl_0002"
down_revision: str | None = "pedictl_0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.add_column("runs", sa.Column("pid", sa.Integer(), nullable=True))
    op.add_column("runs", sa.Column("heartbeat_at", sa.Float(), nullable=True))
    op.add_column("trials", sa.Column("cell", sa.Integer(), nullable=False,
                                      server_default=sa.text("0")))
    op.add_column("trials", sa.Column("config_hash", sa.String(64), nullable=True))
    op.execute(
        "UPDATE trials SET config_hash = "
        "(SELECT runs.config_hash FROM runs WHERE runs.id = trials.run_id)"
    )
    op.create_index("ix_trials_case_config_hash_seed_idx", "trials",
                    ["case", "config_hash", "seed", "idx"])


def downgrade() -> None:
    # Plain DROP COLUMN (SQLite >= 3.35, PostgreSQL), not a batch copy of the tables.
    op.drop_index("ix_trials_case_config_hash_seed_idx", table_name="trials")
    for table, column in (("trials", "config_hash"), ("trials", "cell"),
                          ("runs", "heartbeat_at"), ("runs", "pid")):
        op.execute(f"ALTER TABLE {table} DROP COLUMN {column}")
