"""Backups: a team's rows and files as one archive, and back (backend/transfer/archive.py)."""

from backend.transfer.archive import (
    FORMAT_VERSION,
    RUNNING_ERROR,
    Report,
    TransferError,
    export_team,
    import_team,
)

__all__ = [
    "FORMAT_VERSION",
    "RUNNING_ERROR",
    "Report",
    "TransferError",
    "export_team",
    "import_team",
]
