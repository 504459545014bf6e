"""The compiled steps of the classical compensators: constant bias (the paper's Fig. 3)
and lead + integral."""

from __future__ import annotations

from numba import njit

from nnbc.kernels.codes import Fault
from nnbc.kernels.records import CB, LI, LIS


@njit(cache=True)
def constant_bias_step(p, s, r, e, a, b, diag):
    """The paper's classical approach (Fig. 3): ``u = r + c``, a constant null bias."""
    u = r + p[CB.bias]
    diag[0] = u - r
    diag[1] = 0.0
    return u, Fault.NONE


@njit(cache=True)
def lead_integral_step(p, s, r, e, a, b, diag):
    """Lead + integral: ``u = r + c + I``, ``I += wi Ts/2 g (r + r_prev)`` (trapezoidal
    integral of the lead output), clipped to ``|I| <= limit`` (anti-windup); the gate
    ``g = 1 / (1 + (e/e0)^2)`` integrates near rest only (``e0 = 0``: ``g = 1``)."""
    g = 1.0
    if p[LI.e0] > 0.0:
        q = e / p[LI.e0]
        g = 1.0 / (1.0 + q * q)
    integ = s[LIS.integ] + p[LI.wi_ts2] * g * (r + s[LIS.r_prev])
    integ = min(max(integ, -p[LI.limit]), p[LI.limit])
    s[LIS.integ] = integ
    s[LIS.r_prev] = r
    u = r + p[LI.bias] + integ
    diag[0] = u - r
    diag[1] = integ
    return u, Fault.NONE
