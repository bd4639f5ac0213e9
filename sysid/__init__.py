"""sysid: system identification and cascade control design for two-wheeled balancing robots.

The pipeline, one subpackage or module per stage::

    io (logs, schemas, ingest report) -> data (IOData, Dataset) -> models -> estimate -> validate
    -> identify (the workbench's identification stage) ...

See ``docs/architecture.md``.
"""

from .data import Dataset, IOData, LogData, Segment
from .errors import DataError, InputError, LogFormatError, OptionError, SchemaError
from .estimate import PEMOptions, PEMResult, PolySpec, ProcessResult, armax, arx, bj, oe, pem, process_model
from .identify import IdentifyOptions, identify, load_models, load_models_from_identification
from .io import IngestReport, ReadOptions, load_schema, read_log, read_logs
from .models import PolynomialModel, ProcessModel
from .validate import compare, resid, select_order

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
    "PolynomialModel",
    "ProcessModel",
    "PolySpec",
    "PEMOptions",
    "PEMResult",
    "ProcessResult",
    "pem",
    "arx",
    "armax",
    "oe",
    "bj",
    "process_model",
    "compare",
    "resid",
    "select_order",
    "identify",
    "IdentifyOptions",
    "load_models",
    "load_models_from_identification",
    "InputError",
    "LogFormatError",
    "SchemaError",
    "DataError",
    "OptionError",
]
