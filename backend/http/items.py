"""The GET, PATCH and DELETE routes of one team-scoped row, for every resource that has no
more to them than that (training sessions, trials)."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, status
from pydantic import BaseModel

from backend.db.models import TeamOwned
from backend.http.deps import DB, CurrentUser, get_owned


def _route(fn: Callable[..., Any], params: list[inspect.Parameter]) -> Callable[..., Any]:
    fn.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
    return fn


def item_routes(
    router: APIRouter,
    path: str,
    model: type[TeamOwned],
    out: type[BaseModel],
    patch: type[BaseModel],
) -> None:
    """`{path}/{<name>_id}`: read, update (the fields the body sets) and delete one row of the
    caller's team; another team's row is a 404."""
    name = path.rstrip("s").rsplit("/", 1)[-1]
    key = f"{name}_id"

    def param(n: str, annotation: Any) -> inspect.Parameter:
        return inspect.Parameter(n, inspect.Parameter.KEYWORD_ONLY, annotation=annotation)

    common = [param(key, int), param("user", CurrentUser), param("db", DB)]

    def read(**kw: Any) -> Any:
        return get_owned(kw["db"], model, kw[key], kw["user"])

    def update(**kw: Any) -> Any:
        row = read(**kw)
        for field, value in kw["body"].model_dump(exclude_unset=True).items():
            setattr(row, field, value)
        return row

    def delete(**kw: Any) -> None:
        kw["db"].delete(read(**kw))

    url = f"{path}/{{{key}}}"
    router.add_api_route(
        url, _route(read, common), methods=["GET"], response_model=out, name=f"get_{name}"
    )
    router.add_api_route(
        url,
        _route(update, [*common, param("body", patch)]),
        methods=["PATCH"],
        response_model=out,
        name=f"update_{name}",
    )
    router.add_api_route(
        url,
        _route(delete, common),
        methods=["DELETE"],
        status_code=status.HTTP_204_NO_CONTENT,
        name=f"delete_{name}",
    )
