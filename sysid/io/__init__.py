"""Reading the world: DAQ logs, schemas for foreign logs, the ingest report, and writing logs."""

from .logs import ReadOptions, read_log, read_logs
from .report import FileReport, IngestReport, SegmentInfo
from .schema import Schema, load_schema

__all__ = [
    "ReadOptions",
    "read_log",
    "read_logs",
    "FileReport",
    "IngestReport",
    "SegmentInfo",
    "Schema",
    "load_schema",
]
