"""Compiled step of ``nn-zone``: a network that learns both dead-zone edges online
(docs/zone.md, equations Z1-Z6).

The network: one recurrent tanh unit (the *direction neuron*, eq. Z2) whose self-feedback
makes it bistable, so that it holds the side (+1: the command must leave the zone through
its upper edge b, -1: through a) between motions; two output units ``sigma_R, sigma_L``
(eq. Z3) with disjoint support once the direction neuron is saturated, whose weights are
the edge estimates ``b_hat, a_hat``.  Learning on one side leaves the other side's weight
untouched (eq. Z5: the update of each weight is multiplied by its own unit).

The step never reads the true edges ``a, b`` (it receives them only because every step
has the same signature).
"""

from __future__ import annotations

import math

from numba import njit

from nnbc.kernels.codes import Fault
from nnbc.kernels.records import ZP, ZS

#: Slots of the parameter and state arrays (:class:`~nnbc.kernels.records.ZoneParams`,
#: :class:`~nnbc.kernels.records.ZoneState`).
ZP_SIZE = len(ZP)
ZS_SIZE = len(ZS)


@njit(cache=True, inline="always")
def lowpass_z1(x_prev, x, alpha):
    """Eq. (Z1): first-order low-pass, backward Euler, ``x_f += alpha (x - x_f)``."""
    return x_prev + alpha * (x - x_prev)


@njit(cache=True, inline="always")
def direction_neuron_z2(r_f, rho_prev, h, delta):
    """Eq. (Z2): the recurrent direction unit ``rho = tanh((r_f + h rho_prev) / delta)``.

    With ``h > delta`` it has two stable states near +-1 for ``|r_f| < h - delta``-ish: it
    flips to +1 only when ``r_f`` exceeds about ``+h`` and to -1 below about ``-h``."""
    return math.tanh((r_f + h * rho_prev) / delta)


@njit(cache=True, inline="always")
def output_layer_z3(rho, a_hat, b_hat):
    """Eq. (Z3): ``sigma_R = (1 + rho)/2``, ``sigma_L = (1 - rho)/2``,
    ``w = sigma_R b_hat + sigma_L a_hat``; returns ``(w, sigma_R, sigma_L)``."""
    sr = 0.5 * (1.0 + rho)
    sl = 0.5 * (1.0 - rho)
    return sr * b_hat + sl * a_hat, sr, sl


@njit(cache=True, inline="always")
def command_z4(r, w):
    """Eq. (Z4): the command ``u = r + w`` (the dead-zone inverse: ``D(u) = r`` when the
    estimate of the active edge is exact)."""
    return r + w


@njit(cache=True, inline="always")
def rest_law_z5(r_l, r0, resting):
    """Eq. (Z5a): the learning signals of the two sides at rest, from the low-passed lead
    output ``r_l``: ``g = 1 / (1 + (r_l / r0)^2)`` (near rest only),
    ``eps_R = g max(r_l, 0)``, ``eps_L = g min(r_l, 0)``, both 0 unless ``resting`` (the
    direction neuron has held its side for the dwell time).

    Why: at rest on side R (``rho = +1``) the command ``r + b_hat`` lies inside the zone;
    with ``r > 0`` that means ``b_hat <= b - r < b``: raise ``b_hat`` (the flow this
    starts pins the command at ``b`` while ``r`` decays, so ``b_hat -> b`` from below).
    With ``r < 0`` on side R the rest says nothing about ``b`` that integration could use
    (integrating would move the command through the zone to ``a``): no update.
    Returns ``(eps_R, eps_L)``."""
    if not resting:
        return 0.0, 0.0
    q = r_l / r0
    g = 1.0 / (1.0 + q * q)
    rp = r_l if r_l > 0.0 else 0.0
    return g * rp, g * (r_l - rp)


@njit(cache=True, inline="always")
def chatter_law_z5b(rho_prev, rho, r_f, r0, k_flip, n_dwell, a_hat, b_hat, shrink):
    """Eq. (Z5b): an edge estimate that is too wide makes the sharp inverse relay around
    ``e = 0`` (the direction neuron flips back within the dwell time, near rest,
    ``|r_f| < r0``).  On such a flip the side being left loses ``shrink``: R -> L lowers
    ``b_hat``, L -> R raises ``a_hat``.  Returns ``(a_hat, b_hat, flipped)``."""
    flipped = (rho_prev > 0.0) != (rho > 0.0) and rho_prev != 0.0
    if flipped and abs(r_f) < r0 and k_flip < n_dwell:
        if rho_prev > 0.0:
            b_hat = b_hat - shrink
        else:
            a_hat = a_hat + shrink
    return a_hat, b_hat, flipped


@njit(cache=True, inline="always")
def projection_z6(a_hat, b_hat, lo, hi, wmin):
    """Eq. (Z6): projection onto ``lo <= a_hat``, ``b_hat <= hi``,
    ``b_hat - a_hat >= wmin`` (a convex set; the projection of a point with too small a
    width keeps its midpoint)."""
    a_hat = min(max(a_hat, lo), hi - wmin)
    b_hat = min(max(b_hat, lo + wmin), hi)
    if b_hat - a_hat < wmin:
        m = 0.5 * (a_hat + b_hat)
        m = min(max(m, lo + 0.5 * wmin), hi - 0.5 * wmin)
        a_hat = m - 0.5 * wmin
        b_hat = m + 0.5 * wmin
    return a_hat, b_hat


@njit(cache=True, error_model="numpy")
def zone_step(p, s, r, e, a, b, diag):
    """One sample of ``nn-zone`` (eqs. Z1-Z6); does not read the true edges ``a, b``."""
    # direction neuron on the low-passed lead output (Z1, Z2)
    r_f = lowpass_z1(s[ZS.r_f], r, p[ZP.alpha_r])
    s[ZS.r_f] = r_f
    rho_prev = s[ZS.rho]
    rho = direction_neuron_z2(r_f, rho_prev, p[ZP.h], p[ZP.delta])
    s[ZS.rho] = rho
    a_hat = s[ZS.a_hat]
    b_hat = s[ZS.b_hat]
    w, sr, sl = output_layer_z3(rho, a_hat, b_hat)
    u = command_z4(r, w)
    # learning (Z5a, Z5b) and projection (Z6)
    r_l = lowpass_z1(s[ZS.r_l], r, p[ZP.alpha_l])
    s[ZS.r_l] = r_l
    k_flip = s[ZS.k_flip]
    n_dwell = p[ZP.n_dwell]
    er, el = rest_law_z5(r_l, p[ZP.r0], k_flip >= n_dwell)
    gts = p[ZP.gamma_ts]
    b_hat = b_hat + gts * sr * er
    a_hat = a_hat + gts * sl * el
    a_hat, b_hat, flipped = chatter_law_z5b(rho_prev, rho, r_f, p[ZP.r0], k_flip, n_dwell,
                                            a_hat, b_hat, p[ZP.shrink])
    s[ZS.k_flip] = 0.0 if flipped else min(k_flip + 1.0, n_dwell)
    a_hat, b_hat = projection_z6(a_hat, b_hat, p[ZP.lo], p[ZP.hi], p[ZP.wmin])
    s[ZS.a_hat] = a_hat
    s[ZS.b_hat] = b_hat
    diag[0] = u - r
    diag[1] = rho
    if not (math.isfinite(u) and math.isfinite(a_hat) and math.isfinite(b_hat)
            and math.isfinite(r_l) and math.isfinite(r_f)):
        return u, Fault.STATE
    return u, Fault.NONE
