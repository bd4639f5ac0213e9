"""Balanced model reduction: moved to :mod:`sysid.lti.reduce` (the package's home of LTI numerics); kept here
so that ``from sysid.design.reduce import ...`` goes on working."""

from ..lti.reduce import ReducedModel, _split_unstable, balanced_reduction, hankel_singular_values

__all__ = ["ReducedModel", "balanced_reduction", "hankel_singular_values", "_split_unstable"]
