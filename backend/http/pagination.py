"""One page of a list endpoint: the items and where they sit in the whole."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Generic, TypeVar

from fastapi import Depends, Query
from pydantic import BaseModel
from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

T = TypeVar("T")


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    limit: int
    offset: int


@dataclass
class PageQuery:
    """`?limit=&offset=` of a list endpoint."""

    limit: int = Query(50, ge=1, le=200)
    offset: int = Query(0, ge=0)


PageParams = Annotated[PageQuery, Depends()]


def paginate(db: Session, q: Select, order: object, page: PageQuery) -> dict:
    """One page of `q` (total counted over the whole filtered query)."""
    total = db.scalar(select(func.count()).select_from(q.subquery())) or 0
    items = list(db.scalars(q.order_by(order).limit(page.limit).offset(page.offset)))
    return {"items": items, "total": total, "limit": page.limit, "offset": page.offset}
