"""File downloads of tables: one place that turns a DataFrame into a CSV/Parquet response."""

from __future__ import annotations

import io

import pandas as pd
from fastapi.responses import Response


def attachment(body: bytes | str, filename: str, media_type: str) -> Response:
    return Response(
        body,
        media_type=media_type,
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


def table_response(frame: pd.DataFrame, stem: str, fmt: str) -> Response:
    """`fmt` is "csv" or "parquet"; columns are written as they are (SI units)."""
    if fmt == "parquet":
        buf = io.BytesIO()
        frame.to_parquet(buf, index=False)
        return attachment(buf.getvalue(), f"{stem}.parquet", "application/vnd.apache.parquet")
    return attachment(frame.to_csv(index=False), f"{stem}.csv", "text/csv")
