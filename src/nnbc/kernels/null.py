"""Compiled step of ``nn-null``: integral action plus a learned inverse of the valve's null
region, fed by an integral-to-inverse transfer (docs/null.md, equations N1-N9).

The command is ``u = c + q + phi_sigma(q)``: ``q = r + I`` the lead + integral output (the
flow demand), ``c`` the identified null bias, ``sigma`` the side (+1: the command leaves
the null region through its upper edge, -1: through the lower one), held with hysteresis,
and ``phi_sigma`` a piecewise-linear network over the flow demand on that side (``nk``
hat-function units per side, output weights ``theta``; ``nk = 1`` is the two-edge
ablation, ``phi = sigma theta_sigma0``).  The learning law hands the integral over to the
active side's units without moving the command (a bumpless transfer), during motion and
at rest alike, so the integrator only carries what the inverse does not yet know.

Every stage is scalar code in a fixed operation order (for the C translator).  The step
never reads the true edges ``a, b`` (it receives them only because every step has the
same signature).
"""

from __future__ import annotations

import math

from numba import njit

from nnbc.kernels.codes import Fault
from nnbc.kernels.records import NULL_UNITS_MAX, NUP, NUS, NUS_THETA_L, NUS_THETA_R

# Layouts: :class:`~nnbc.kernels.records.NullParams` (``p[NUP.h]``) and
# :class:`~nnbc.kernels.records.NullState` (``s[NUS.side]``), the side-R weights from
# ``NUS_THETA_R``, the side-L weights from ``NUS_THETA_L`` (``NULL_UNITS_MAX`` each).


@njit(cache=True, inline="always")
def clamp_n1(i_new, i_max):
    """Eq. (N1)'s clamp ``|I| <= i_max`` (also after the give-back of N9d)."""
    if i_new > i_max:
        i_new = i_max
    if i_new < -i_max:
        i_new = -i_max
    return i_new


@njit(cache=True, inline="always")
def integrator_n1(i_prev, r, r_prev, e, de_f, u_prev, ki, e_int, de_int, i_max, u_lo,
                  u_hi):
    """Eq. (N1): integral action with conditional anti-windup, Tustin:
    ``dI = ki (r + r_prev)`` (``ki = wi Ts / 2``), not integrated while ``|e| > e_int`` or
    ``|de_f| > de_int`` (conditional integration: large and fast transients are the
    lead's, slow errors the integrator's) nor while the previous
    command sat at a limit and ``dI`` would push it further; then clamped to
    ``|I| <= i_max``."""
    d = ki * (r + r_prev)
    if abs(e) > e_int:
        d = 0.0
    if abs(de_f) > de_int:
        d = 0.0
    if u_prev >= u_hi and d > 0.0:
        d = 0.0
    if u_prev <= u_lo and d < 0.0:
        d = 0.0
    return clamp_n1(i_prev + d, i_max)


@njit(cache=True, inline="always")
def lowpass_n2(x_prev, x, alpha):
    """Eq. (N2): first-order low-pass, backward Euler, ``x_f += alpha (x - x_f)``."""
    return x_prev + alpha * (x - x_prev)


@njit(cache=True, inline="always")
def side_n3(q_f, side_prev, h):
    """Eq. (N3): the side with hysteresis: +1 once ``q_f > h``, -1 once ``q_f < -h``,
    otherwise the previous side (0 at the start: the sign of ``q_f``)."""
    if q_f > h:
        return 1.0
    if q_f < -h:
        return -1.0
    if side_prev == 0.0:
        if q_f >= 0.0:
            return 1.0
        return -1.0
    return side_prev


@njit(cache=True, inline="always")
def unit_n4(x, j, dx, nk):
    """Eq. (N4): hat function ``j`` of the piecewise-linear network over ``x >= 0``:
    ``Lambda_j(x) = max(0, 1 - |x / dx - j|)``, the last unit held at 1 beyond its
    centre (so that ``sum_j Lambda_j(x) = 1`` for every ``x >= 0``)."""
    z = x / dx
    if j == nk - 1 and z >= j:
        return 1.0
    v = 1.0 - abs(z - j)
    if v < 0.0:
        return 0.0
    return v


@njit(cache=True, inline="always")
def inverse_n5(s, off, x, dx, nk):
    """Eq. (N5): the network's output on one side, ``sum_j theta_j Lambda_j(x)`` (the
    weights of that side start at ``s[NUS_THETA_R + off]``, ``off`` 0 for side R and
    ``NULL_UNITS_MAX`` for side L: one array region of the state, indexed at run time)."""
    acc = 0.0
    for j in range(nk):
        acc = acc + s[NUS_THETA_R + off + j] * unit_n4(x, j, dx, nk)
    return acc


@njit(cache=True, inline="always")
def command_n6(c, q, side, phi):
    """Eq. (N6): the command ``u = c + q + sigma phi``."""
    return c + q + side * phi


@njit(cache=True, inline="always")
def transfer_n7(s, off, other, i_val, side, x, dx, nk, gamma_ts, couple):
    """Eq. (N7): the integral-to-inverse transfer.  ``d = gamma Ts I`` leaves the
    integrator and enters the active side's units in proportion to their activation,
    ``theta_sigma,j += sigma d Lambda_j(x)``: the command does not move
    (``sum_j Lambda_j = 1``, ``sigma^2 = 1``).  The other side's edge moves with it by
    ``couple d`` (``theta_-sigma,j -= sigma couple d``, every unit): a null shift moves
    both edges; with ``couple < 1`` the width is learned too (the other side's next rest
    corrects the rest).  The inactive side does not enter the command, so this keeps it
    still as well.  Returns the new integral."""
    d = gamma_ts * i_val
    g0 = 1.0 - x / dx
    if g0 < 0.0:
        g0 = 0.0
    for j in range(nk):
        s[NUS_THETA_R + off + j] = (s[NUS_THETA_R + off + j]
                                    + side * d * unit_n4(x, j, dx, nk))
        s[NUS_THETA_R + other + j] = s[NUS_THETA_R + other + j] - side * couple * d * g0
    return i_val - d


@njit(cache=True, inline="always")
def shrink_n8(s, nk, side_prev, side, q_f, r0, k_flip, n_dwell, shrink):
    """Eq. (N8): a flip of the side near rest (``|q_f| < r0``) within the dwell time of the
    previous flip is relay chatter from a too-wide inverse: the side being left moves
    its curve inwards by ``shrink`` (every unit: its edge moves).  Returns ``flipped``."""
    flipped = side_prev != 0.0 and side_prev != side
    if flipped and abs(q_f) < r0 and k_flip < n_dwell:
        off = 0
        if side_prev < 0.0:
            off = NULL_UNITS_MAX
        for j in range(nk):
            s[NUS_THETA_R + off + j] = s[NUS_THETA_R + off + j] - shrink
    return flipped


@njit(cache=True, inline="always")
def project_n9(th, lo, hi):
    """Eq. (N9a): box projection of one weight onto ``[lo, hi]``."""
    return min(max(th, lo), hi)


@njit(cache=True, inline="always")
def project_width_n9(th_r0, th_l0, wmin):
    """Eq. (N9b): the zero-flow edges keep a width ``theta_R0 + theta_L0 >= wmin``
    (the projection onto that half plane keeps the difference)."""
    w = th_r0 + th_l0
    if w < wmin:
        d = 0.5 * (wmin - w)
        th_r0 = th_r0 + d
        th_l0 = th_l0 + d
    return th_r0, th_l0


@njit(cache=True, inline="always")
def give_back_n9(i_val, side, phi_before, phi_after, i_max):
    """Eq. (N9d): what the projections took from the active side's output at this
    sample's demand returns to the integral, ``I += sigma (phi_before - phi_after)``
    (clamped as in N1): the projections neither move the command nor leak the integral."""
    return clamp_n1(i_val + side * (phi_before - phi_after), i_max)


@njit(cache=True, inline="always")
def identify_n10(cnt, settled, n_id):
    """Eq. (N10): samples in a row the identifying condition has held (0 when broken),
    and whether it has held for ``n_id`` samples."""
    if settled:
        cnt = cnt + 1.0
    else:
        cnt = 0.0
    return cnt, cnt >= n_id


@njit(cache=True, error_model="numpy")
def null_step(p, s, r, e, a, b, diag):
    """One sample of ``nn-null`` (eqs. N1-N10); does not read the true edges ``a, b``."""
    nk = int(p[NUP.nk])
    dx = p[NUP.dx]
    # error rate (N2 on the backward difference), integral action (N1), the flow
    # demand q = r + I
    de_f = lowpass_n2(s[NUS.de_f], (e - s[NUS.e_prev]) * p[NUP.inv_ts], p[NUP.alpha_d])
    if s[NUS.side] == 0.0:
        de_f = 0.0  # the first sample has no previous error
    s[NUS.de_f] = de_f
    s[NUS.e_prev] = e
    i_val = integrator_n1(s[NUS.integ], r, s[NUS.r_prev], e, de_f, s[NUS.u_prev], p[NUP.ki],
                          p[NUP.e_int], p[NUP.de_int], p[NUP.i_max], p[NUP.u_lo], p[NUP.u_hi])
    s[NUS.r_prev] = r
    q = r + i_val
    # side with hysteresis on the filtered demand (N2, N3)
    q_f = lowpass_n2(s[NUS.q_f], q, p[NUP.alpha_f])
    s[NUS.q_f] = q_f
    side_prev = s[NUS.side]
    side = side_n3(q_f, side_prev, p[NUP.h])
    s[NUS.side] = side
    off = 0  # the active side's weights (N5), and the other side's
    other = NULL_UNITS_MAX
    if side < 0.0:
        off = NULL_UNITS_MAX
        other = 0
    x = side * q
    if x < 0.0:
        x = 0.0
    # learned inverse and command (N4-N6)
    phi = inverse_n5(s, off, x, dx, nk)
    u = command_n6(p[NUP.c], q, side, phi)
    # learning: transfer (N7) after the dwell, shrink on chatter (N8), projection (N9)
    k_flip = s[NUS.k_flip]
    n_dwell = p[NUP.n_dwell]
    if k_flip >= n_dwell:
        i_val = transfer_n7(s, off, other, i_val, side, x, dx, nk, p[NUP.gamma_ts],
                            p[NUP.couple])
    phi_before = inverse_n5(s, off, x, dx, nk)
    flipped = shrink_n8(s, nk, side_prev, side, q_f, p[NUP.r0], k_flip,
                        n_dwell, p[NUP.shrink])
    th_r0, th_l0 = project_width_n9(s[NUS_THETA_R], s[NUS_THETA_L], p[NUP.wmin])
    s[NUS_THETA_R] = th_r0
    s[NUS_THETA_L] = th_l0
    lo = p[NUP.th_lo]
    hi = p[NUP.th_hi]
    for j in range(nk):
        s[NUS_THETA_R + j] = project_n9(s[NUS_THETA_R + j], lo, hi)
        s[NUS_THETA_L + j] = project_n9(s[NUS_THETA_L + j], lo, hi)
    i_val = give_back_n9(i_val, side, phi_before, inverse_n5(s, off, x, dx, nk),
                         p[NUP.i_max])
    s[NUS.k_flip] = 0.0 if flipped else min(k_flip + 1.0, n_dwell)
    s[NUS.integ] = i_val
    s[NUS.u_prev] = u
    # identification monitor (N10): a rest held on one side after the dwell, the
    # integral handed over, the lead output small and pushing towards that side's edge
    r_l = lowpass_n2(s[NUS.r_l], r, p[NUP.alpha_l])
    s[NUS.r_l] = r_l
    rid = p[NUP.r_id]
    settled = (k_flip >= n_dwell and abs(q_f) < rid and abs(r_l) < rid
               and abs(i_val) < p[NUP.i_tol] and side * r_l > -0.1 * rid)
    cnt_r, id_r = identify_n10(s[NUS.cnt_r], settled and side > 0.0, p[NUP.n_id])
    cnt_l, id_l = identify_n10(s[NUS.cnt_l], settled and side < 0.0, p[NUP.n_id])
    s[NUS.cnt_r] = cnt_r
    s[NUS.cnt_l] = cnt_l
    if id_r:
        s[NUS.est_r] = u - r
        s[NUS.id_r] = 1.0
    if id_l:
        s[NUS.est_l] = u - r
        s[NUS.id_l] = 1.0
    diag[0] = u - r
    diag[1] = i_val
    if not (math.isfinite(u) and math.isfinite(i_val) and math.isfinite(q_f)
            and math.isfinite(r_l) and math.isfinite(de_f)):
        return u, Fault.STATE
    return u, Fault.NONE
