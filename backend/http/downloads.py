"""File downloads of tables: one place that turns a DataFrame into a CSV/Parquet response."""

from __future__ import annotations

import io
import re
from pathlib import PurePosixPath, PureWindowsPath

import pandas as pd
from fastapi.responses import Response


def attachment(body: bytes | str, filename: str, media_type: str) -> Response:
    return Response(
        body,
        media_type=media_type,
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


FORMULA = ("=", "+", "-", "@", "\t", "\r")


def safe_filename(name: str) -> str:
    """A download name without folders, quotes or control characters (fallback: 'file')."""
    base = PureWindowsPath(PurePosixPath(name or "").name).name
    base = re.sub(r'[\x00-\x1f\x7f"\\/;]+', "_", base).strip(" .")
    return base[:150] or "file"


def neutralise_formulas(frame: pd.DataFrame) -> pd.DataFrame:
    """Text cells a spreadsheet would run as a formula (starting with = + - @, tab or CR)
    get a leading apostrophe (OWASP's CSV injection advice); numbers stay numbers."""
    out = frame.copy()
    for col in out.columns:
        if out[col].dtype == object:
            out[col] = out[col].map(
                lambda v: f"'{v}" if isinstance(v, str) and v.startswith(FORMULA) else v
            )
    return out


def table_response(frame: pd.DataFrame, stem: str, fmt: str) -> Response:
    """`fmt` is "csv" or "parquet"; columns are written as they are (SI units); CSV text
    cells are neutralised against formula injection."""
    if fmt == "parquet":
        buf = io.BytesIO()
        frame.to_parquet(buf, index=False)
        return attachment(buf.getvalue(), f"{stem}.parquet", "application/vnd.apache.parquet")
    return attachment(neutralise_formulas(frame).to_csv(index=False), f"{stem}.csv", "text/csv")
