"""RFC 9457 problem+json error responses, one shape for every error the API returns."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ConfigDict, ValidationError
from sqlalchemy.exc import OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException

PROBLEM_JSON = "application/problem+json"
DB_RETRY_AFTER_S = 2
log = logging.getLogger(__name__)


class Problem(BaseModel):
    """RFC 9457 problem details; refusals of a request body add `errors` (field, message)."""

    model_config = ConfigDict(extra="allow")
    type: str = "about:blank"
    title: str
    status: int
    detail: str = ""


_PROBLEM_SCHEMA = {"schema": {"$ref": "#/components/schemas/Problem"}}
# the errors any API route may answer, documented once for all (app.include_router)
ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    status: {"model": Problem, "description": text, "content": {PROBLEM_JSON: _PROBLEM_SCHEMA}}
    for status, text in {
        400: "bad request",
        401: "no valid token",
        403: "not allowed for this role",
        404: "not found, or another team's",
        409: "conflicts with the current state",
        413: "upload over the size limit",
        422: "invalid request: the problem names each field",
        429: "too many requests (failed logins, the team's job quota)",
        503: "the database or the job queue is not answering: try again (Retry-After)",
    }.items()
}


def problem(
    status: int, title: str, detail: str = "", headers: dict[str, str] | None = None, **extra: Any
) -> JSONResponse:
    body = {"type": "about:blank", "title": title, "status": status, "detail": detail, **extra}
    return JSONResponse(body, status_code=status, media_type=PROBLEM_JSON, headers=headers)


class ApiProblem(HTTPException):
    """Raise from a route for a problem+json response with extra members."""

    def __init__(self, status: int, title: str, detail: str = "", **extra: Any) -> None:
        super().__init__(status_code=status, detail=detail)
        self.title = title
        self.extra = extra


def _message(msg: str) -> str:
    return msg.removeprefix("Value error, ")


def validation_errors(errors: list[dict[str, Any]], prefix: list, tag: Any = None) -> list[dict]:
    """Errors with their path in the request; `tag` (a discriminated union's, e.g. the job
    kind) is dropped from the path, which then reads as the request's own field names."""
    out = []
    for e in errors:
        loc = list(e.get("loc", ()))
        if tag is not None and len(loc) > 1 and loc[1] == tag:
            del loc[1]
        out.append(
            {"loc": [*prefix, *loc], "msg": _message(e.get("msg", "")), "type": e.get("type", "")}
        )
    return out


def problem_of(errors: list[dict], title: str = "Invalid request") -> ApiProblem:
    """A 422 whose detail names the first offending field by its path."""
    first = errors[0] if errors else {"loc": [], "msg": ""}
    where = ".".join(str(p) for p in first["loc"])
    return ApiProblem(
        422, title, f"{where}: {first['msg']}" if where else first["msg"], errors=errors
    )


def invalid_request(
    exc: ValidationError, prefix: list, title: str = "Invalid request"
) -> ApiProblem:
    return problem_of(validation_errors(exc.errors(), prefix), title)


HtmlError = Callable[[Request, int, str, str], Response]
TITLES = {401: "Unauthorized", 403: "Forbidden", 404: "Not Found", 409: "Conflict"}


def _is_page(request: Request) -> bool:
    """A browser page of the dashboard (the REST API, /docs and the static files answer
    problem+json; an htmx request gets its partial-sized problem too)."""
    path = request.url.path
    api = path.startswith(("/api/", "/docs", "/redoc", "/openapi", "/static/"))
    return not api and not request.headers.get("HX-Request")


def install(app: FastAPI, html: HtmlError | None = None) -> None:
    """problem+json for every error; `html` renders the errors of page routes as pages."""

    def answer(request: Request, status: int, title: str, detail: str, headers=None, **extra):  # noqa: ANN001, ANN003, ANN202
        if html is not None and _is_page(request):
            return html(request, status, title, detail)
        return problem(status, title, detail, headers, **extra)

    @app.exception_handler(ApiProblem)
    async def _api_problem(request: Request, exc: ApiProblem) -> Response:
        return answer(
            request, exc.status_code, exc.title, str(exc.detail), exc.headers, **exc.extra
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        title = TITLES.get(exc.status_code, "Error")
        return answer(
            request, exc.status_code, title, str(exc.detail), getattr(exc, "headers", None)
        )

    @app.exception_handler(OperationalError)
    async def _database_down(request: Request, exc: OperationalError) -> Response:
        # a database restarting or failing over is the service's, not the client's: 503 and
        # when to try again, so a client's retry finds it back (bench/bench_faults.py)
        log.warning("database unavailable for %s %s: %s", request.method, request.url.path, exc)
        headers = {"Retry-After": str(DB_RETRY_AFTER_S)}
        detail = "The database is not answering; try again in a few seconds."
        return answer(request, 503, "Database unavailable", detail, headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> Response:
        body = exc.body if isinstance(exc.body, dict) else {}
        errors = validation_errors(exc.errors(), [], tag=body.get("kind"))
        p = problem_of(errors)
        return answer(request, p.status_code, p.title, str(p.detail), None, **p.extra)
