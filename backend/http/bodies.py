"""Bases of the request and response bodies: a strict request body, a row read from the
database, and the PATCH body derived from a model (every field optional)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, create_model
from pydantic.fields import FieldInfo


class Body(BaseModel):
    """A request body: unknown fields are refused."""

    model_config = ConfigDict(extra="forbid")


class RowOut(BaseModel):
    """A response built from a database row."""

    model_config = ConfigDict(from_attributes=True)
    id: int


def patch_of(model: type[BaseModel], exclude: tuple[str, ...] = ()) -> type[Body]:
    """The PATCH body of `model`: the same fields and bounds, each optional (unset: kept)."""
    fields: dict[str, Any] = {
        name: (
            f.annotation | None,
            FieldInfo.merge_field_infos(f, default=None, default_factory=None),
        )
        for name, f in model.model_fields.items()
        if name not in exclude
    }
    return create_model(f"{model.__name__.removesuffix('In')}Patch", __base__=Body, **fields)
