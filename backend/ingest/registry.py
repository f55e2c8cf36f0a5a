"""Reader registry: pick a reader by sniffed content and file extension.

``read_recording`` is the single entry point the upload endpoints call. Every failure is
an ``IngestError``; unexpected exceptions inside a reader are wrapped into one so that a
malformed upload can never surface as a 500.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from backend.ingest.errors import IngestError
from backend.ingest.parsed import ParsedRecording

MAX_UPLOAD_BYTES = 256 * 1024 * 1024  # a 10-min 2 kHz multi-channel CSV is ~100 MB

Sniffer = Callable[[bytes, str], bool]
ReadFn = Callable[[bytes, str], ParsedRecording]


@dataclass(frozen=True)
class Reader:
    """A registered format: ``sniff(head, filename)`` says whether it claims the file."""

    name: str
    device_kind: str
    extensions: tuple[str, ...]
    sniff: Sniffer
    read: ReadFn
    description: str = ""


_READERS: list[Reader] = []


def register(reader: Reader) -> Reader:
    """Add a reader; later registrations are tried first (more specific CSV dialects)."""
    _READERS.insert(0, reader)
    return reader


def readers() -> list[Reader]:
    _load_builtin()
    return list(_READERS)


def _load_builtin() -> None:
    # Imported lazily so the registry module itself has no heavy imports.
    from backend.ingest import readers as _  # noqa: F401


def sha256_of(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _load(source: str | Path | bytes, filename: str | None, max_bytes: int) -> tuple[bytes, str]:
    if isinstance(source, bytes | bytearray | memoryview):
        data = bytes(source)
        name = filename or "upload"
    else:
        path = Path(source)
        name = filename or path.name
        try:
            size = path.stat().st_size
        except OSError as exc:
            raise IngestError(name, f"cannot open file: {exc.strerror}") from exc
        if size > max_bytes:
            raise IngestError(
                name, f"file is {size / 1e6:.1f} MB", expected=f"at most {max_bytes / 1e6:.0f} MB"
            )
        data = path.read_bytes()
    if len(data) > max_bytes:
        raise IngestError(
            name, f"file is {len(data) / 1e6:.1f} MB", expected=f"at most {max_bytes / 1e6:.0f} MB"
        )
    if not data or (len(data) < 1 << 16 and not data.strip()):
        raise IngestError(name, "file is empty", expected="a device recording")
    return data, name


def find_reader(data: bytes, filename: str, device_kind: str | None = None) -> Reader:
    """Return the reader that claims ``data``; IngestError naming supported formats if none."""
    head = data[:4096]
    ext = Path(filename).suffix.lower().lstrip(".")
    # readers with device_kind "" hold several kinds (StartLab schemas); checked after reading
    candidates = [
        r for r in readers() if device_kind in (None, r.device_kind, "") or not r.device_kind
    ]
    for r in candidates:
        if r.sniff(head, filename):
            return r
    known = sorted({e for r in candidates for e in r.extensions})
    what = f"a {device_kind} recording" if device_kind else "a supported recording"
    raise IngestError(
        filename,
        f"not recognised as {what} (extension '.{ext}')" if ext else f"not recognised as {what}",
        expected="one of: " + ", ".join("." + e for e in known) + " (see docs/csv-schemas.md)",
    )


def read_recording(
    source: str | Path | bytes,
    filename: str | None = None,
    device_kind: str | None = None,
    *,
    max_bytes: int = MAX_UPLOAD_BYTES,
) -> ParsedRecording:
    """Parse one upload (path or raw bytes) into a ParsedRecording, or raise IngestError.

    ``device_kind`` restricts the readers tried (e.g. "goniometer" for a Delsys CSV).
    """
    data, name = _load(source, filename, max_bytes)
    reader = find_reader(data, name, device_kind)
    digest = sha256_of(data)
    box = [data]
    del data  # the reader holds the only reference and may free a large upload early
    try:
        rec = reader.read(box.pop(), name)
    except IngestError:
        raise
    except (MemoryError, KeyboardInterrupt):
        raise
    except Exception as exc:  # a library choking on a malformed file is still bad input
        raise IngestError(
            name,
            f"could not be read as {reader.description or reader.name}: "
            f"{type(exc).__name__}: {exc}",
            expected=f"a valid {reader.name} file",
        ) from exc
    if device_kind is not None and rec.device_kind != device_kind:
        raise IngestError(
            name,
            f"this is a {rec.device_kind} recording ({rec.format})",
            expected=f"a {device_kind} recording",
        )
    if not rec.streams or all(len(s.data) == 0 for s in rec.streams.values()):
        raise IngestError(name, "contains no samples", expected="at least one data record")
    rec.sha256 = digest
    return rec
