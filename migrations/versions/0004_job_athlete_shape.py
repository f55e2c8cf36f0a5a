"""job settings: the athlete in the record's shape

Jobs stored the simulation's athlete as {overrides, strength_left, strength_right,
c1_overrides}; the settings contract has one shape for the athlete record and the
simulation: {segments, strength: {left, right, c1}}. Queued jobs must run after the upgrade,
so every stored settings.athlete (and a sweep's settings.base.athlete) is rewritten.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-17
"""

import copy
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

job = sa.table("job", sa.column("id", sa.Integer), sa.column("settings", sa.JSON))
OLD = {"overrides": "segments", "strength_left": "left", "strength_right": "right"}


def _new(a: dict) -> dict:
    out = {k: v for k, v in a.items() if k not in (*OLD, "c1_overrides")}
    if "overrides" in a:
        out["segments"] = a["overrides"]
    strength = {side: a[old] for old, side in OLD.items() if old != "overrides" and old in a}
    if "c1_overrides" in a:
        strength["c1"] = a["c1_overrides"]
    if strength:
        out["strength"] = strength
    return out


def _old(a: dict) -> dict:
    out = {k: v for k, v in a.items() if k not in ("segments", "strength")}
    if "segments" in a:
        out["overrides"] = a["segments"]
    s = a.get("strength") or {}
    for key, old in (
        ("left", "strength_left"),
        ("right", "strength_right"),
        ("c1", "c1_overrides"),
    ):
        if key in s:
            out[old] = s[key]
    return out


def _rewrite(convert, needs) -> None:  # noqa: ANN001
    conn = op.get_bind()
    for jid, settings in conn.execute(sa.select(job.c.id, job.c.settings)).all():
        if not isinstance(settings, dict):
            continue
        changed = copy.deepcopy(settings)
        for holder in (changed, changed.get("base")):
            athlete = holder.get("athlete") if isinstance(holder, dict) else None
            if isinstance(athlete, dict) and needs(athlete):
                holder["athlete"] = convert(athlete)
        if changed != settings:
            conn.execute(sa.update(job).where(job.c.id == jid).values(settings=changed))


def upgrade() -> None:
    _rewrite(_new, lambda a: bool({*OLD, "c1_overrides"} & set(a)))


def downgrade() -> None:
    _rewrite(_old, lambda a: bool({"segments", "strength"} & set(a)))
