"""Rendering pages: the Jinja2 templates, their filters (numbers in the units a coach reads),
and the static files, vendored Plotly.js and htmx included (no CDN)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from fastapi import Request
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.templating import Jinja2Templates

from frontend.units import UNITS

FRONTEND_DIR = Path(__file__).resolve().parent
STATIC_DIR = FRONTEND_DIR / "static"
# plotly.js's basic bundle (scatter, bar, pie: all the pages draw): 1.1 MB against the plotly
# package's 4.8 MB full bundle of the same version; bench/bench_pages.py measured the trial
# page 1.08 -> 0.65 s and the result page 1.09 -> 0.81 s (median of 7 loads)
PLOTLY_JS = STATIC_DIR / "vendor" / "plotly-basic-3.7.0.min.js"
HTMX_JS = "/static/vendor/htmx-2.0.11.min.js"
# versioned URL: the browser may keep it for good
PLOTLY_URL = "/static/vendor/plotly-basic-3.7.0.min.js"
IMMUTABLE = {"Cache-Control": "public, max-age=31536000, immutable"}

templates = Jinja2Templates(directory=FRONTEND_DIR / "templates")


def number(v: Any, digits: int = 3) -> str:
    """A measured or simulated figure: `digits` significant digits, or an em dash."""
    if v is None or isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return "—"
    if v == 0:
        return "0"
    if abs(v) < 1e-3:
        return f"{v:.{max(digits - 1, 0)}e}"
    mag = math.floor(math.log10(abs(v)))
    decimals = max(0, digits - 1 - mag)
    return f"{v:,.{decimals}f}"


def in_unit(v: Any, si: str, digits: int = 3) -> str:
    """An SI value shown in the unit a coach reads ("rad" -> °, "rad/s" -> rpm, "m/s" -> km/h)."""
    if not isinstance(v, int | float) or isinstance(v, bool):
        return "—"
    u = UNITS.get(si)
    return f"{number(u.show(v), digits)} {u.label}" if u else f"{number(v, digits)} {si}"


templates.env.filters["number"] = number
templates.env.filters["in_unit"] = in_unit
templates.env.filters["tojson_attr"] = lambda v: json.dumps(v)
templates.env.globals["HTMX_JS"] = HTMX_JS
templates.env.globals["PLOTLY_JS"] = PLOTLY_URL


def render(request: Request, name: str, status_code: int = 200, **context: Any) -> HTMLResponse:
    """A page (or an htmx partial) with the request's CSRF token and user in its context."""
    context.setdefault("user", getattr(request.state, "user", None))
    context["csrf"] = getattr(request.state, "csrf", "")
    return templates.TemplateResponse(request, name, context, status_code=status_code)


def plotly_js() -> FileResponse:
    return FileResponse(PLOTLY_JS, media_type="text/javascript", headers=IMMUTABLE)
