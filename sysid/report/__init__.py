"""Figures and reports."""

from .figures import plot_uncertainty

__all__ = ["plot_uncertainty"]
