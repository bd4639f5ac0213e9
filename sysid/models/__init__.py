"""Model classes: polynomial (idpoly convention) and first-order continuous process models."""

from .polynomial import PolynomialModel
from .process import ProcessModel, first_order_zoh

__all__ = ["PolynomialModel", "ProcessModel", "first_order_zoh"]
