"""Array namespaces for the formulas of :mod:`uavbc_ros.core.physics`.

Every formula takes an ``xp`` argument: ``numpy`` (the default, what the planner runs) or
:data:`CASADI` (the symbolic model of :mod:`uavbc_ros.core.reference.reference_ipopt`).  A formula
uses only arithmetic operators and the functions below, so one definition serves both.
"""

from __future__ import annotations

import math

import numpy as np


class CasadiNamespace:
    """The few functions the formulas call, on CasADi expressions (imported when used)."""

    @staticmethod
    def exp(x):
        """Return e^x, element-wise."""
        import casadi
        return casadi.exp(x)

    @staticmethod
    def log2(x):
        """Return the base-2 logarithm, element-wise, as ln(x) / ln(2)."""
        import casadi
        return casadi.log(x) / math.log(2.0)

    @staticmethod
    def asarray(x, dtype=None):
        """Return ``x`` unchanged: CasADi expressions are already arrays."""
        return x


#: The namespace argument for CasADi expressions.
CASADI = CasadiNamespace()


def as_float_array(x, xp=np):
    """Return ``x`` as a float array: np.asarray for numpy, ``x`` itself for CasADi."""
    return xp.asarray(x, dtype=float)
