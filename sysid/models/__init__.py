"""Model classes: polynomial (idpoly convention) and first-order continuous process models."""

from .process import first_order_zoh

__all__ = ["first_order_zoh"]
