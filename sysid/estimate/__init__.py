"""Estimation: specifications, the PEM engine, starting values and the public estimators."""

from .polyfit import PEMResult, armax, arx, bj, oe, pem
from .processfit import ProcessResult, process_model
from .spec import PEMOptions, PolySpec

__all__ = ["PEMResult", "ProcessResult", "PEMOptions", "PolySpec", "pem", "arx", "armax", "oe", "bj",
           "process_model"]
