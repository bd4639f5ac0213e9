"""Model classes: polynomial (idpoly convention) and first-order continuous process models."""

from .frequency import FrequencyResponse
from .polynomial import Orders, PolynomialModel
from .process import ProcessModel, first_order_zoh

__all__ = ["FrequencyResponse", "Orders", "PolynomialModel", "ProcessModel", "first_order_zoh"]
