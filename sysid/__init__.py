"""sysid: system identification and cascade control design for two-wheeled balancing robots.

The pipeline, one subpackage or module per stage::

    io (logs, schemas, ingest report) -> data (IOData, Dataset) -> models -> estimate -> validate
    -> identify (the workbench's identification stage; its models: model_table; models.json:
    io.models_json) -> weights (the uncertainty stage) -> design

See ``docs/architecture.md``.

The public names below are imported on first use (PEP 562), so ``import sysid`` (and the
console scripts, which must handle Ctrl-C from their first line on) does not pull in numpy,
scipy, pandas and control before they are needed.  ``from sysid import X`` and ``sysid.X``
work for every name of ``__all__`` as with eager imports.
"""

import importlib as _importlib
import sys as _sys
import types as _types

TYPE_CHECKING = False  # not typing.TYPE_CHECKING: importing typing costs the console scripts 2.5 ms

__version__ = "0.1.0"

# public name -> the submodule (relative to this package) that defines it
_EXPORTS = {
    "IOData": ".data",
    "Dataset": ".data",
    "LogData": ".data",
    "Segment": ".data",
    "ReadOptions": ".io",
    "read_log": ".io",
    "read_logs": ".io",
    "load_schema": ".io",
    "IngestReport": ".io",
    "PolynomialModel": ".models",
    "ProcessModel": ".models",
    "PolySpec": ".estimate",
    "PEMOptions": ".estimate",
    "PEMResult": ".estimate",
    "ProcessResult": ".estimate",
    "pem": ".estimate",
    "arx": ".estimate",
    "armax": ".estimate",
    "oe": ".estimate",
    "bj": ".estimate",
    "process_model": ".estimate",
    "compare": ".validate",
    "resid": ".validate",
    "select_order": ".validate",
    "identify": ".identify",
    "IdentifyOptions": ".identify",
    "validate_models": ".identify",
    "load_models": ".io.models_json",
    "load_models_from_identification": ".io.models_json",
    "load_signal_levels": ".io.models_json",
    "model_weights": ".weights",
    "UncertaintyOptions": ".weights",
    "design_cascade": ".design",
    "CascadeOptions": ".design",
    "plot_uncertainty": ".report",
    "InputError": ".errors",
    "LogFormatError": ".errors",
    "SchemaError": ".errors",
    "DataError": ".errors",
    "OptionError": ".errors",
    "NumericalError": ".errors",
}

__all__ = list(_EXPORTS)

if TYPE_CHECKING:  # what static tools see: the eager imports
    from .data import Dataset, IOData, LogData, Segment
    from .errors import DataError, InputError, LogFormatError, NumericalError, OptionError, SchemaError
    from .estimate import PEMOptions, PEMResult, PolySpec, ProcessResult, armax, arx, bj, oe, pem, process_model
    from .design import CascadeOptions, design_cascade
    from .identify import IdentifyOptions, identify, validate_models
    from .io import IngestReport, ReadOptions, load_schema, read_log, read_logs
    from .io.models_json import load_models, load_models_from_identification, load_signal_levels
    from .models import PolynomialModel, ProcessModel
    from .report import plot_uncertainty
    from .validate import compare, resid, select_order
    from .weights import UncertaintyOptions, model_weights
del TYPE_CHECKING


def __getattr__(name):
    """Import a public name's submodule on first use and keep the name here."""
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(_importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


class _Package(_types.ModuleType):
    """The package's module type: a public name that is also a submodule's name (``identify``,
    the function, in ``sysid/identify.py``) stays the public object when the import system binds
    the loaded submodule onto the package (``from sysid.identify import ...`` does that), as with
    the eager ``from .identify import identify``; the submodule itself stays in ``sys.modules``."""

    def __setattr__(self, name, value):
        if (name in _EXPORTS and isinstance(value, _types.ModuleType)
                and value.__name__ == f"{self.__name__}.{name}" and hasattr(value, name)):
            value = getattr(value, name)
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
