"""Text decoding and column checks shared by the CSV/TXT readers."""

from __future__ import annotations

import io
import re
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pacsv

from backend.ingest.errors import IngestError


def decode_text(data: bytes) -> str:
    """UTF-8 (BOM stripped) or, failing that, Latin-1 (Joule/SRM headers use 8-bit codes)."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def parse_xml(data: bytes, file: str, what: str, expected: str) -> ET.Element:
    """The root element of an XML export; malformed XML is an IngestError."""
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        raise IngestError(file, f"malformed {what} XML: {exc}", expected=expected) from exc


def first_line(head: bytes) -> str:
    text = head.lstrip(b"\xef\xbb\xbf").split(b"\n", 1)[0]
    return text.decode("latin-1").strip("\r")


# the system allocator returns freed parse buffers to the OS (jemalloc keeps them cached)
_POOL = pa.system_memory_pool()


def read_table(
    data: bytes | str, file: str, *, sep: str = ",", skiprows: int = 0, header: bool = True
) -> pd.DataFrame:
    """Parse delimited text with the pyarrow CSV reader (fast, low memory); a ragged or
    unparsable table is an IngestError. Non-UTF-8 text is re-read as Latin-1."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    read = pacsv.ReadOptions(
        skip_rows=skiprows, autogenerate_column_names=not header, block_size=1 << 24
    )
    parse = pacsv.ParseOptions(delimiter=sep)
    conv = pacsv.ConvertOptions(strings_can_be_null=True)
    try:
        try:
            table = pacsv.read_csv(pa.BufferReader(raw), read, parse, conv, memory_pool=_POOL)
        except pa.ArrowInvalid as exc:
            if "UTF8" not in str(exc) and "utf8" not in str(exc).lower():
                raise
            table = pacsv.read_csv(
                io.BytesIO(raw.decode("latin-1").encode("utf-8")), read, parse, conv
            )
    except pa.ArrowInvalid as exc:
        msg = str(exc)
        if "Empty CSV file" in msg:
            raise IngestError(file, "no header or data rows", expected="a header line") from exc
        m = re.search(r"Expected (\d+) columns, got (\d+)", msg)
        if m:
            raise IngestError(
                file,
                f"a row has {m.group(2)} fields, the header {m.group(1)}",
                expected="the same number of fields on every row",
            ) from exc
        raise IngestError(
            file, f"malformed table: {msg.splitlines()[0]}", expected="comma/tab-separated values"
        ) from exc
    # self_destruct frees each Arrow column once converted (peak memory of big uploads)
    df = table.to_pandas(self_destruct=True, split_blocks=True)
    del table
    df.columns = [str(c).strip() for c in df.columns]
    if len(df) == 0:
        raise IngestError(file, "header but no data rows", expected="at least 2 data rows")
    return df


def require_columns(df: pd.DataFrame, file: str, columns: list[str]) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise IngestError(
            file,
            f"missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}",
            column=missing[0],
            expected="columns "
            + ", ".join(columns)
            + f" (found: {', '.join(map(str, df.columns[:12]))})",
        )


def numeric(
    df: pd.DataFrame,
    file: str,
    column: str,
    *,
    row_offset: int = 1,
    missing: tuple[str, ...] = (),
) -> np.ndarray:
    """Column as float; a non-numeric cell is an IngestError naming its row.

    Cells equal to one of ``missing`` (a device's no-data marker such as "--") become NaN.
    """
    s = df[column]
    if missing:
        s = s.mask(s.astype(str).str.strip().isin(missing))
    if s.dtype.kind in "fiu":
        return s.to_numpy(dtype=float)
    v = pd.to_numeric(s, errors="coerce")
    bad = v.isna() & s.notna() & (s.astype(str).str.strip() != "")
    if bad.any():
        i = int(np.argmax(bad.to_numpy()))
        raise IngestError(
            file,
            f"'{s.iloc[i]}' is not a number",
            column=column,
            row=i + row_offset,
            expected="a number",
        )
    return v.to_numpy(dtype=float)
