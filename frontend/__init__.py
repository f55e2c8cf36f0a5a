"""StartLab's browser pages: Jinja2 templates, htmx and a few plain ES modules, Plotly.js's
basic bundle (static/vendor); served by backend.app (no Node, no CDN)."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.responses import RedirectResponse, Response
from fastapi.staticfiles import StaticFiles


def install(app: FastAPI) -> None:
    """Mount the static files and the page routes on the application."""
    from frontend.pages import athletes, jobs, login, results, trials, viewer
    from frontend.session import LoginRequired
    from frontend.web import PLOTLY_URL, STATIC_DIR, plotly_js

    app.add_api_route(PLOTLY_URL, plotly_js, include_in_schema=False)
    _api_docs(app)
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    for module in (login, athletes, trials, jobs, results, viewer):
        app.include_router(module.router)

    @app.exception_handler(LoginRequired)
    async def _login(request: Request, exc: LoginRequired) -> Response:
        if request.headers.get("HX-Request"):
            return Response(status_code=401, headers={"HX-Redirect": exc.next_url})
        return RedirectResponse(exc.next_url, status_code=303)


def _api_docs(app: FastAPI) -> None:
    """/docs (Swagger UI) and /redoc from vendored files: they work with no internet."""
    from fastapi.openapi.docs import (
        get_redoc_html,
        get_swagger_ui_html,
        get_swagger_ui_oauth2_redirect_html,
    )

    vendor = "/static/vendor"

    def docs() -> Response:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url,
            title=f"{app.title} - docs",
            oauth2_redirect_url="/docs/oauth2-redirect",
            swagger_js_url=f"{vendor}/swagger-ui-5.36.0/swagger-ui-bundle.js",
            swagger_css_url=f"{vendor}/swagger-ui-5.36.0/swagger-ui.css",
            swagger_favicon_url="/static/favicon.svg",
        )

    def redoc() -> Response:
        return get_redoc_html(
            openapi_url=app.openapi_url,
            title=f"{app.title} - ReDoc",
            redoc_js_url=f"{vendor}/redoc-2.5.4.standalone.js",
            redoc_favicon_url="/static/favicon.svg",
            with_google_fonts=False,
        )

    app.add_api_route("/docs", docs, include_in_schema=False)
    app.add_api_route(
        "/docs/oauth2-redirect", get_swagger_ui_oauth2_redirect_html, include_in_schema=False
    )
    app.add_api_route("/redoc", redoc, include_in_schema=False)


def error_page(request: Request, status: int, title: str, detail: str) -> Response:
    """An error of a page route as a page (the REST API answers problem+json)."""
    from frontend.web import render

    return render(request, "error.html", status_code=status, title=title, detail=detail)
