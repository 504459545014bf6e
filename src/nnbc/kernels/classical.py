"""Fault codes and the compiled steps of the classical compensators (constant bias,
lead + integral)."""

from __future__ import annotations

from numba import njit

# Fault codes returned by steps and by the loop.
FAULT_NONE = 0


FAULT_COMMAND = 1


FAULT_POSITION = 2


FAULT_WEIGHTS = 3


FAULT_STATE = 4


KIND_CONSTANT_BIAS = 0


KIND_LEAD_INTEGRAL = 1


@njit(cache=True)
def constant_bias_step(p, s, r, e, a, b, diag):
    u = r + p[0]
    diag[0] = u - r
    diag[1] = 0.0
    return u, FAULT_NONE


@njit(cache=True)
def lead_integral_step(p, s, r, e, a, b, diag):
    if p[3] > 0.0:  # the error gate 1 / (1 + (e/e0)^2)
        q = e / p[3]
        g = 1.0 / (1.0 + q * q)
    else:
        g = 1.0
    integ = s[0] + p[1] * g * (r + s[1])
    integ = min(max(integ, -p[2]), p[2])
    s[0] = integ
    s[1] = r
    u = r + p[0] + integ
    diag[0] = u - r
    diag[1] = integ
    return u, FAULT_NONE
