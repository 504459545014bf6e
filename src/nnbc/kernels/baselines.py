"""Compiled steps of the baselines: oracle inverse and adaptive dead-zone inverse."""

from __future__ import annotations

import math

from numba import njit

from nnbc.kernels.codes import Fault
from nnbc.kernels.plant import eq1_dead_zone
from nnbc.kernels.records import AP, AS, OP


@njit(cache=True)
def oracle_step(p, s, r, e, a, b, diag):
    """The smoothed exact inverse of the TRUE zone (reads ``a, b``: not realisable):
    ``u = r + (a + b)/2 + (b - a)/2 tanh(r / delta)``."""
    u = r + 0.5 * (a + b) + 0.5 * (b - a) * math.tanh(r / p[OP.delta])
    diag[0] = u - r
    diag[1] = eq1_dead_zone(u, a, b)  # the valve flow of the true zone
    return u, Fault.NONE


@njit(cache=True)
def adaptive_step(p, s, r, e, a, b, diag):
    """Adaptive dead-zone inverse (Tao & Kokotovic 1994, smooth form of Zhou et al.
    2006): ``u = r + phi_R b_hat + phi_L a_hat``, ``phi_R = (1 + tanh(r/delta))/2``;
    gradient updates gated to rest, projected onto ``[lo, hi]``."""
    rho = math.tanh(r / p[AP.delta])
    phr = 0.5 * (1.0 + rho)
    phl = 1.0 - phr
    ah = s[AS.a_hat]
    bh = s[AS.b_hat]
    u = r + phr * bh + phl * ah
    ee = e / p[AP.e0]
    rr = r / p[AP.r0]
    e = e / (1.0 + ee * ee) / (1.0 + rr * rr)
    ah = min(max(ah + p[AP.gamma_ts] * phl * e, p[AP.lo]), p[AP.hi])
    bh = min(max(bh + p[AP.gamma_ts] * phr * e, p[AP.lo]), p[AP.hi])
    if ah > bh:
        m = 0.5 * (ah + bh)
        ah = m
        bh = m
    s[AS.a_hat] = ah
    s[AS.b_hat] = bh
    diag[0] = u - r
    diag[1] = bh
    if not (math.isfinite(ah) and math.isfinite(bh)):
        return u, Fault.STATE
    return u, Fault.NONE
