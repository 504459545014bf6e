"""Dispatch of the compensator step on its integer kind."""

from __future__ import annotations

import numpy as np
from numba import njit

from nnbc.kernels.baselines import adaptive_step, oracle_step
from nnbc.kernels.classical import (
    constant_bias_step,
    lead_integral_step,
)
from nnbc.kernels.codes import Fault, Kind
from nnbc.kernels.zone import zone_step


@njit(cache=True)
def comp_step(kind, p, s, r, e, a, b, diag):
    """Dispatch to the compensator step of ``kind`` (every kind but the NN one, which the
    loop calls directly with its settings record: a record passed through one more call
    costs ~15 % of the NN loop's time)."""
    if kind == Kind.CONSTANT_BIAS:
        return constant_bias_step(p, s, r, e, a, b, diag)
    if kind == Kind.LEAD_INTEGRAL:
        return lead_integral_step(p, s, r, e, a, b, diag)
    if kind == Kind.ORACLE:
        return oracle_step(p, s, r, e, a, b, diag)
    if kind == Kind.ADAPTIVE:
        return adaptive_step(p, s, r, e, a, b, diag)
    if kind == Kind.ZONE:
        return zone_step(p, s, r, e, a, b, diag)
    return np.nan, Fault.COMMAND
