"""Behavior segments of a trial (tasks: behaviors chained in one world, each judged alone).

Revision ID: pedictl_0003
Revises: pedictl_0002
Create Date: 2026-12-16

- ``segments``: one row per behavior segment of a trial -- name, behavior, span [s], outcome
  (``not_reached`` for a task's behavior after a failed one) and reason. A single behavior is
  one segment spanning the trial.
- ``transitions.segment`` / ``predictions.segment``: the segment (``segments.seq``) each
  switch and prediction belongs to.

Existing trials get their segments here: a task trial's from the ``segments`` list its
params carried before this revision, any other trial one segment named by its behavior.
Only CREATE TABLE, ADD COLUMN and INSERT: no table is recreated.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "pedictl_0003"
down_revision: str | None = "pedictl_0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _finite(v: object) -> float | None:
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


def upgrade() -> None:
    op.create_table(
        "segments",
        sa.Column("trial_id", sa.Integer(), nullable=False),
        sa.Column("seq", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(100), nullable=False),
        sa.Column("behavior", sa.String(100), nullable=False),
        sa.Column("t0_s", sa.Float(), nullable=True),
        sa.Column("t1_s", sa.Float(), nullable=True),
        sa.Column("outcome", sa.String(16), nullable=False),
        sa.Column("reason", sa.Text(), nullable=False),
        sa.CheckConstraint("outcome IN ('success', 'failure', 'truncated', 'error', 'not_reached')",
                           name="segment_outcome"),
        sa.ForeignKeyConstraint(["trial_id"], ["trials.id"], name="fk_segments_trial_id_trials",
                                ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("trial_id", "seq", name="pk_segments"),
    )
    op.add_column("transitions", sa.Column("segment", sa.Integer(), nullable=True))
    op.add_column("predictions", sa.Column("segment", sa.Integer(), nullable=True))
    conn = op.get_bind()
    rows = []
    for tid, case, outcome, reason, sim_t, params in conn.execute(
            sa.text('SELECT id, "case", outcome, reason, sim_time_s, params FROM trials')):
        p = params if isinstance(params, dict) else json.loads(params or "{}")
        segs = p.get("segments") if isinstance(p, dict) else None
        if isinstance(segs, list) and segs:
            for k, sg in enumerate(segs):
                rows.append({"trial_id": tid, "seq": k, "name": str(sg.get("name")),
                             "behavior": str(sg.get("behavior", sg.get("name"))),
                             "t0_s": _finite(sg.get("t0_s")), "t1_s": _finite(sg.get("t1_s")),
                             "outcome": str(sg.get("outcome")), "reason": str(sg.get("reason", ""))})
        else:
            name = str((p.get("behavior") if isinstance(p, dict) else None) or case)
            rows.append({"trial_id": tid, "seq": 0, "name": name, "behavior": name, "t0_s": 0.0,
                         "t1_s": _finite(sim_t), "outcome": outcome, "reason": reason})
    if rows:
        conn.execute(sa.text("INSERT INTO segments (trial_id, seq, name, behavior, t0_s, t1_s, outcome, reason) "
                             "VALUES (:trial_id, :seq, :name, :behavior, :t0_s, :t1_s, :outcome, :reason)"), rows)


def downgrade() -> None:
    for table in ("predictions", "transitions"):
        op.execute(f"ALTER TABLE {table} DROP COLUMN segment")
    op.drop_table("segments")
