"""Estimation: specifications, the PEM engine, starting values and the public estimators."""

from .polyfit import PEMResult, armax, arx, bj, oe, pem
from .spec import PEMOptions, PolySpec

__all__ = ["PEMResult", "PEMOptions", "PolySpec", "pem", "arx", "armax", "oe", "bj"]
