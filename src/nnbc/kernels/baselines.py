"""Compiled steps of the baselines: oracle inverse and adaptive dead-zone inverse."""

from __future__ import annotations

import math

from numba import njit

from nnbc.kernels.codes import Fault
from nnbc.kernels.plant import eq1_dead_zone


@njit(cache=True)
def oracle_step(p, s, r, e, a, b, diag):
    u = r + 0.5 * (a + b) + 0.5 * (b - a) * math.tanh(r / p[0])
    diag[0] = u - r
    diag[1] = eq1_dead_zone(u, a, b)  # the valve flow of the true zone
    return u, Fault.NONE


@njit(cache=True)
def adaptive_step(p, s, r, e, a, b, diag):
    rho = math.tanh(r / p[1])
    phr = 0.5 * (1.0 + rho)
    phl = 1.0 - phr
    ah = s[0]
    bh = s[1]
    u = r + phr * bh + phl * ah
    ee = e / p[4]
    rr = r / p[5]
    e = e / (1.0 + ee * ee) / (1.0 + rr * rr)
    ah = min(max(ah + p[0] * phl * e, p[2]), p[3])
    bh = min(max(bh + p[0] * phr * e, p[2]), p[3])
    if ah > bh:
        m = 0.5 * (ah + bh)
        ah = m
        bh = m
    s[0] = ah
    s[1] = bh
    diag[0] = u - r
    diag[1] = bh
    if not (math.isfinite(ah) and math.isfinite(bh)):
        return u, Fault.STATE
    return u, Fault.NONE
