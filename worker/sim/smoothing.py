"""Smooth (C-infinity) replacements of max/abs/sign used by the models.

All functions work on floats, NumPy arrays and CasADi SX/MX alike (they only use
arithmetic, sqrt and tanh, which CasADi overloads through NumPy's ufunc protocol).
"""

from __future__ import annotations

import numpy as np


def _casadi(x) -> bool:
    # by module, so that this file (and the parameter classes that import it) loads without
    # CasADi in the API process; a CasADi symbol implies CasADi is already imported
    return type(x).__module__.startswith("casadi")


def _sqrt(x):
    if _casadi(x):
        import casadi as ca

        return ca.sqrt(x)
    return np.sqrt(x)


def _tanh(x):
    if _casadi(x):
        import casadi as ca

        return ca.tanh(x)
    return np.tanh(x)


def pos(x, eps: float):
    """Smooth max(x, 0) = (x + sqrt(x^2 + eps^2)) / 2; error <= eps/2, at x = 0."""
    return 0.5 * (x + _sqrt(x * x + eps * eps))


def neg(x, eps: float):
    """Smooth max(-x, 0); pos(x) - neg(x) = x exactly."""
    return 0.5 * (-x + _sqrt(x * x + eps * eps))


def sabs(x, eps: float):
    """Smooth |x| = sqrt(x^2 + eps^2); error <= eps, at x = 0."""
    return _sqrt(x * x + eps * eps)


def step(x, width: float):
    """Smooth Heaviside 0..1 = (1 + tanh(x / width)) / 2."""
    return 0.5 * (1.0 + _tanh(x / width))


def ssign(x, width: float):
    """Smooth sign = tanh(x / width)."""
    return _tanh(x / width)
