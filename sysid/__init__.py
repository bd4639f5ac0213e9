"""sysid: system identification and cascade control design for two-wheeled balancing robots.

The pipeline, one subpackage or module per stage::

    io (logs, schemas, ingest report) -> data (IOData, Dataset) -> ...

See ``docs/architecture.md``.
"""

from .data import Dataset, IOData, LogData, Segment
from .errors import DataError, InputError, LogFormatError, OptionError, SchemaError
from .io import IngestReport, ReadOptions, load_schema, read_log, read_logs

__version__ = "0.1.0"

__all__ = [
    "IOData",
    "Dataset",
    "LogData",
    "Segment",
    "ReadOptions",
    "read_log",
    "read_logs",
    "load_schema",
    "IngestReport",
    "InputError",
    "LogFormatError",
    "SchemaError",
    "DataError",
    "OptionError",
]
