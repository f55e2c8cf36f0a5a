"""One page of a list endpoint: the items and where they sit in the whole."""

from __future__ import annotations

from typing import Generic, TypeVar

from pydantic import BaseModel
from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

T = TypeVar("T")


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    limit: int
    offset: int


def paginate(db: Session, q: Select, order: object, limit: int, offset: int) -> dict:
    """One page of `q` (total counted over the whole filtered query)."""
    total = db.scalar(select(func.count()).select_from(q.subquery())) or 0
    items = list(db.scalars(q.order_by(order).limit(limit).offset(offset)))
    return {"items": items, "total": total, "limit": limit, "offset": offset}
