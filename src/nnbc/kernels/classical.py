"""The compiled steps of the classical compensators: constant bias (the paper's Fig. 3)
and lead + integral."""

from __future__ import annotations

from numba import njit

from nnbc.kernels.codes import Fault


@njit(cache=True)
def constant_bias_step(p, s, r, e, a, b, diag):
    u = r + p[0]
    diag[0] = u - r
    diag[1] = 0.0
    return u, Fault.NONE


@njit(cache=True)
def lead_integral_step(p, s, r, e, a, b, diag):
    g = 1.0
    if p[3] > 0.0:
        q = e / p[3]
        g = 1.0 / (1.0 + q * q)
    integ = s[0] + p[1] * g * (r + s[1])
    integ = min(max(integ, -p[2]), p[2])
    s[0] = integ
    s[1] = r
    u = r + p[0] + integ
    diag[0] = u - r
    diag[1] = integ
    return u, Fault.NONE
