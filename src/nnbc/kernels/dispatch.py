"""Dispatch of the compensator step on its integer kind."""

from __future__ import annotations

import numpy as np
from numba import njit

from nnbc.kernels.baselines import KIND_ADAPTIVE, KIND_ORACLE, adaptive_step, oracle_step
from nnbc.kernels.classical import (
    FAULT_COMMAND,
    KIND_CONSTANT_BIAS,
    KIND_LEAD_INTEGRAL,
    constant_bias_step,
    lead_integral_step,
)
from nnbc.kernels.null import KIND_NULL, null_step
from nnbc.kernels.zone import KIND_ZONE, zone_step


@njit(cache=True)
def comp_step(kind, p, s, r, e, a, b, diag):
    """Dispatch to the compensator step of ``kind`` (every kind but the NN one, which the
    loop calls directly with its settings record: a record passed through one more call
    costs ~15 % of the NN loop's time)."""
    if kind == KIND_CONSTANT_BIAS:
        return constant_bias_step(p, s, r, e, a, b, diag)
    if kind == KIND_LEAD_INTEGRAL:
        return lead_integral_step(p, s, r, e, a, b, diag)
    if kind == KIND_ORACLE:
        return oracle_step(p, s, r, e, a, b, diag)
    if kind == KIND_ADAPTIVE:
        return adaptive_step(p, s, r, e, a, b, diag)
    if kind == KIND_ZONE:
        return zone_step(p, s, r, e, a, b, diag)
    if kind == KIND_NULL:
        return null_step(p, s, r, e, a, b, diag)
    return np.nan, FAULT_COMMAND
