"""Experiment-data pipeline: readers, sync, calibration, compare, export, synthetic trials."""

from backend.ingest.errors import IngestError
from backend.ingest.parsed import ParsedRecording, ParsedStream
from backend.ingest.registry import read_recording

__all__ = ["IngestError", "ParsedRecording", "ParsedStream", "read_recording"]
