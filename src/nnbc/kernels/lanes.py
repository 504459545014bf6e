"""Compiled lanes loop: many NN runs in lockstep, SIMD across runs."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from nnbc.kernels.classical import (
    FAULT_COMMAND,
    FAULT_NONE,
    FAULT_POSITION,
    FAULT_STATE,
    FAULT_WEIGHTS,
)
from nnbc.kernels.fasttanh import tanh_small
from nnbc.kernels.nn import (
    HDR,
    LAW_PAPER,
    LAW_SELMIC,
    LAW_TRACKING,
    P_BIAS,
    P_DALPHA,
    P_DEW,
    P_E0,
    P_EPS1,
    P_EPSDE,
    P_EPSW,
    P_GAMMA,
    P_IN1,
    P_K1,
    P_K2,
    P_LAM,
    P_LAW,
    P_MU,
    P_N1,
    P_N2,
    P_S,
    P_SELF,
    P_SIGMA,
    P_T,
    P_TS,
    P_WMAX,
    S_DEDT,
    S_EPREV,
    S_EXTRA,
    S_RMAX,
    S_STARTED,
    S_WNN,
)


@njit(cache=True, error_model="numpy", inline="always")
def _zero4(ac):
    for q in range(4):
        for i in range(ac.shape[1]):
            ac[q, i] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _combine4(ac, out):
    """``out = (s0 + s1) + (s2 + s3)``, the combination of ``nn._dot``'s partial sums."""
    for i in range(out.shape[0]):
        out[i] = (ac[0, i] + ac[1, i]) + (ac[2, i] + ac[3, i])


@njit(cache=True, error_model="numpy")
def _layer1_dot(p, ow, ob, xn, out, w, n, ac, res):
    """``out[j] = tanh(p[ow + j] xn + p[ob + j])`` for every lane (the rational branch,
    ``fasttanh.tanh_small``: every pre-activation is known to be small) and, in the same
    pass, ``res = nn._dot(w, out)`` (row ``j`` goes to partial sum ``j % 4``, the rows
    after the last multiple of four to sum 0, in order)."""
    nb = xn.shape[0]
    _zero4(ac)
    m = n - n % 4
    for j in range(n):
        q = j & 3 if j < m else 0
        for i in range(nb):
            v = tanh_small(p[ow + j, i] * xn[i] + p[ob + j, i])
            out[j, i] = v
            ac[q, i] += w[j, i] * v
    _combine4(ac, res)


@njit(cache=True, error_model="numpy")
def _layer2_dot(p, ow1, ow2, ob, x1, x2, out, w, n, ac, res):
    """:func:`_layer1_dot` for the two-input layer of NN2."""
    nb = x1.shape[0]
    _zero4(ac)
    m = n - n % 4
    for j in range(n):
        q = j & 3 if j < m else 0
        for i in range(nb):
            v = tanh_small(p[ow1 + j, i] * x1[i] + p[ow2 + j, i] * x2[i] + p[ob + j, i])
            out[j, i] = v
            ac[q, i] += w[j, i] * v
    _combine4(ac, res)


@njit(cache=True, error_model="numpy")
def _sq_dot(x, n, ac, res):
    """``res = nn._dot(x, x)`` over rows ``j < n`` (per lane)."""
    nb = res.shape[0]
    _zero4(ac)
    m = n - n % 4
    for j in range(n):
        q = j & 3 if j < m else 0
        for i in range(nb):
            v = x[j, i]
            ac[q, i] += v * v
    _combine4(ac, res)


@njit(cache=True, error_model="numpy")
def _update_norm(w, sig, c, lk, lconst, ts, n, ac, res):
    """The elementwise law ``w[j] <- w[j] + ts (c sig[j] - l w[j])`` (``l = lk`` per lane,
    or the constant ``lconst`` if ``lk`` is empty) and, in the same pass, the squared
    norm ``res = nn._dot(w, w)`` of the updated weights."""
    nb = res.shape[0]
    _zero4(ac)
    m = n - n % 4
    if lk.shape[0] == 0:
        for j in range(n):
            q = j & 3 if j < m else 0
            for i in range(nb):
                v = w[j, i] + ts * (c[i] * sig[j, i] - lconst * w[j, i])
                w[j, i] = v
                ac[q, i] += v * v
    else:
        for j in range(n):
            q = j & 3 if j < m else 0
            for i in range(nb):
                v = w[j, i] + ts * (c[i] * sig[j, i] - lk[i] * w[j, i])
                w[j, i] = v
                ac[q, i] += v * v
    _combine4(ac, res)


#: Work arrays (one per lane each) of :func:`nn_step_lanes`.
N_WORK = 14


@njit(cache=True, error_model="numpy")
def nn_step_lanes(p, started, W, Wi, sg, sgi, eprev, dedt, wnn, rmax,
                  r, e, u, cf, d0, d1,
                  x1n, x2n, xs, xn, scale, nn1, ee, rf, cw, ci, li, q, nw, nwi, ac, none):
    """:func:`nn.nn_step` for every lane ``i`` (the same operations in the same order).

    ``p`` (p_size, B): column ``i`` is lane ``i``'s parameter vector (the header rows are
    equal across lanes; every lane uses the fast tanh and its pre-activations are known to
    be small, so the hidden layers take ``fasttanh.tanh_small``); ``started``: whether a
    previous sample exists (the same for every lane).  State, updated in place: ``W``
    (n1, B), ``Wi`` (n2, B), ``sg`` (n1, B), ``sgi`` (n2, B) (hidden outputs), ``eprev``,
    ``dedt``, ``wnn`` (the previous, then this sample's NN2 output), ``rmax`` (B,).
    In: ``r, e``; out: ``u``, ``cf`` (fault code), ``d0 = u - r``, ``d1 = tau_hat``.  The
    rest is work space, one array each (so that every loop over the lanes touches few
    arrays and vectorises); ``ac`` (4, B) holds the partial sums of the dot products,
    which are accumulated in the passes that produce their operands; ``none`` is an
    empty array."""
    nb = r.shape[0]
    law = int(p[P_LAW, 0])
    n1 = int(p[P_N1, 0])
    n2 = int(p[P_N2, 0])
    ts = p[P_TS, 0]
    oV = HDR
    ov0 = HDR + n1
    oVi0 = HDR + 2 * n1
    oVi1 = oVi0 + n2
    ov0i = oVi1 + n2
    dalpha = p[P_DALPHA, 0]
    epsw = p[P_EPSW, 0]
    epsde = p[P_EPSDE, 0]
    selfref = p[P_SELF, 0] != 0.0
    c = p[P_BIAS, 0]
    in1 = p[P_IN1, 0]
    eps1 = p[P_EPS1, 0]
    # 1. de/dt
    if started:
        for i in range(nb):
            raw = (e[i] - eprev[i]) / ts
            dedt[i] = dedt[i] + dalpha * (raw - dedt[i])
    else:
        for i in range(nb):
            dedt[i] = dedt[i] + dalpha * (0.0 - dedt[i])
    for i in range(nb):
        eprev[i] = e[i]
    # 2. NN2 input, normalised
    if selfref:
        for i in range(nb):
            x1 = r[i] + wnn[i]
            x1n[i] = x1 / (abs(x1) + epsw)
    else:
        for i in range(nb):
            x1n[i] = r[i] / (abs(r[i]) + epsw)
    for i in range(nb):
        x2n[i] = dedt[i] / (abs(dedt[i]) + epsde)
    # 3. NN2 forward and w_NN
    _layer2_dot(p, oVi0, oVi1, ov0i, x1n, x2n, sgi, Wi, n2, ac, wnn)
    # 4. command; 5. NN1 forward
    for i in range(nb):
        u[i] = r[i] + c + wnn[i]
    if in1 == 0.0:
        for i in range(nb):
            xs[i] = r[i] + wnn[i]
    else:
        for i in range(nb):
            xs[i] = u[i]
    for i in range(nb):
        rmax[i] = max(rmax[i], abs(xs[i]))
    for i in range(nb):
        scale[i] = rmax[i] + eps1
    for i in range(nb):
        xn[i] = xs[i] / scale[i]
    _layer1_dot(p, oV, ov0, xn, sg, W, n1, ac, nn1)
    if law == LAW_PAPER:
        for i in range(nb):
            d1[i] = nn1[i]
    else:
        for i in range(nb):
            d1[i] = xs[i] - nn1[i]
    for i in range(nb):
        ee[i] = r[i] - d1[i]          # E
    for i in range(nb):
        d0[i] = u[i] - r[i]
    if law == LAW_TRACKING:
        e0 = p[P_E0, 0]
        dew = p[P_DEW, 0]
        for i in range(nb):
            qq = e[i] / e0
            rf[i] = (dew * dedt[i] + e[i]) / (1.0 + qq * qq)
    else:
        lam = p[P_LAM, 0]
        for i in range(nb):
            rf[i] = dedt[i] + lam * e[i]
    # 6. tuning laws (each weight update also accumulates the new squared norm)
    S = p[P_S, 0]
    T = p[P_T, 0]
    k1 = p[P_K1, 0]
    k2 = p[P_K2, 0]
    if law == LAW_SELMIC:
        for i in range(nb):
            q[i] = 0.0
        for j in range(n1):
            for i in range(nb):
                sj = sg[j, i]
                q[i] += W[j, i] * (1.0 - sj * sj) * p[oV + j, i]
        for i in range(nb):
            q[i] /= scale[i]          # slope
        _sq_dot(Wi, n2, ac, nwi)      # ||Wi||^2 before the update
        for i in range(nb):
            cw[i] = -S * wnn[i] * rf[i] / scale[i]
        for i in range(nb):
            li[i] = k1 * S * abs(rf[i])   # lw
        _zero4(ac)
        m1 = n1 - n1 % 4
        for j in range(n1):
            qj = j & 3 if j < m1 else 0
            for i in range(nb):
                sj = sg[j, i]
                v = W[j, i] + ts * (cw[i] * ((1.0 - sj * sj) * p[oV + j, i]) - li[i] * W[j, i])
                W[j, i] = v
                ac[qj, i] += v * v
        _combine4(ac, nw)
        for i in range(nb):
            ci[i] = T * rf[i] * q[i]
        for i in range(nb):
            arf = abs(rf[i])
            li[i] = k1 * T * arf + k2 * T * arf * math.sqrt(nwi[i])
        _update_norm(Wi, sgi, ci, li, 0.0, ts, n2, ac, nwi)
    else:
        for i in range(nb):
            cw[i] = -S * ee[i]
        _update_norm(W, sg, cw, none, k1 * S, ts, n1, ac, nw)
        if law == LAW_TRACKING:
            gamma = p[P_GAMMA, 0]
            mu = p[P_MU, 0]
            sigma = p[P_SIGMA, 0]
            _sq_dot(sgi, n2, ac, q)
            for i in range(nb):
                ci[i] = gamma / (q[i] + mu) * rf[i]
            for i in range(nb):
                li[i] = k2 * T * abs(rf[i]) + sigma
            _update_norm(Wi, sgi, ci, li, 0.0, ts, n2, ac, nwi)
        else:
            for i in range(nb):
                ci[i] = T * ee[i]
            _update_norm(Wi, sgi, ci, none, k2 * T, ts, n2, ac, nwi)
    wmax2 = p[P_WMAX, 0] * p[P_WMAX, 0]
    for i in range(nb):
        f = FAULT_NONE
        if not (math.isfinite(nw[i]) and math.isfinite(nwi[i]) and math.isfinite(u[i])
                and math.isfinite(dedt[i])):
            f = FAULT_STATE
        elif nw[i] > wmax2 or nwi[i] > wmax2:
            f = FAULT_WEIGHTS
        cf[i] = f


# The per-lane state of the loop (working copies, one 1-D array each).
(L_Z0, L_Z1, L_Z2, L_Z3, L_LZ, L_HP, L_HL, L_ABS, L_SQ, L_MAX, L_U2, L_TV, L_UP, L_CNT,
 L_EPREV, L_DEDT, L_WNN, L_RMAX) = range(18)


N_LANE_STATE = 18


@njit(cache=True, error_model="numpy")
def _store(i, ls, W, Wi, sg, sgi, z, lz, hs, acc, cs, n1, n2, started):
    """Write lane ``i``'s working state into the loop's state arrays (``cs`` in the
    layout of :func:`nn.layout`)."""
    z[0, i] = ls[L_Z0, i]
    z[1, i] = ls[L_Z1, i]
    z[2, i] = ls[L_Z2, i]
    z[3, i] = ls[L_Z3, i]
    lz[i] = ls[L_LZ, i]
    hs[0, i] = ls[L_HP, i]
    hs[1, i] = ls[L_HL, i]
    for q in range(7):
        acc[q, i] = ls[L_ABS + q, i]
    for j in range(n1):
        cs[j, i] = W[j, i]
        cs[n1 + n2 + S_EXTRA + j, i] = sg[j, i]
    for j in range(n2):
        cs[n1 + j, i] = Wi[j, i]
        cs[2 * n1 + n2 + S_EXTRA + j, i] = sgi[j, i]
    t0 = n1 + n2
    cs[t0 + S_WNN, i] = ls[L_WNN, i]
    cs[t0 + S_EPREV, i] = ls[L_EPREV, i]
    cs[t0 + S_DEDT, i] = ls[L_DEDT, i]
    cs[t0 + S_RMAX, i] = ls[L_RMAX, i]
    cs[t0 + S_STARTED, i] = 1.0 if started else 0.0


@njit(cache=True, error_model="numpy")
def _reset(i, ls, W, Wi):
    """Make a stopped lane's working state harmless (zeros; it is never stored again)."""
    for q in range(ls.shape[0]):
        ls[q, i] = 0.0
    ls[L_UP, i] = np.nan
    for j in range(W.shape[0]):
        W[j, i] = 0.0
    for j in range(Wi.shape[0]):
        Wi[j, i] = 0.0


@njit(cache=True, error_model="numpy")
def _stop(i, code, k, alive, fault, kstop, ls, W, Wi, sg, sgi, z, lz, hs, acc, cs, n1, n2,
          started):
    """Lane ``i`` stopped at sample ``k`` with fault ``code``: if it was running, store its
    states (those at the fault) and mark it; in any case make its working state harmless.
    Returns 1 if it was running, else 0."""
    lost = 0
    if alive[i]:
        fault[i] = code
        kstop[i] = k
        _store(i, ls, W, Wi, sg, sgi, z, lz, hs, acc, cs, n1, n2, started)
        alive[i] = False
        lost = 1
    _reset(i, ls, W, Wi)
    return lost


#: Logged samples per block of :func:`closed_loop_lanes` (see :func:`_flush`).
LOG_BLOCK = 256


@njit(cache=True, error_model="numpy")
def _flush(blk, m, j, log_y, log_r, log_u, log_d):
    """Copy ``m`` samples of the sample-major block into columns ``j ..`` of the
    lane-major logs."""
    for i in range(blk.shape[2]):
        for t in range(m):
            log_y[i, j + t] = blk[t, 0, i]
            log_r[i, j + t] = blk[t, 1, i]
            log_u[i, j + t] = blk[t, 2, i]
            log_d[i, j + t, 0] = blk[t, 3, i]
            log_d[i, j + t, 1] = blk[t, 4, i]


@njit(cache=True, error_model="numpy")
def closed_loop_lanes(ref, a, b, col, noise, hold, quant, hyst, hs,
                      num, den, out_par, z,
                      lb0, lb1, la1, lz,
                      cp, cs, started,
                      u_lo, u_hi, decim, j0,
                      log_y, log_r, log_u, log_d, acc, fault, kstop):
    """:func:`kernel.closed_loop` (paper plant structure, NN compensator) for ``B`` lanes.

    Per sample: ``ref, a, b`` (n, R): the reference and the true zone edges, lane ``i``
    uses column ``col[i]``; ``hold`` (n,), shared.  Per lane: ``noise`` (n, B) (or
    (0, B): none); states ``hs``
    (2, B), ``z`` (4, B), ``lz`` (B,), ``cs`` (s_size, B), ``acc`` (7, B); parameters
    ``cp`` (p_size, B); ``started``: whether the lanes have run before (all alike); logs
    ``log_y, log_r, log_u`` (B, m), ``log_d`` (B, m, 2) (lane-major: row ``i`` is lane
    ``i``'s log), written from column ``j0`` on.  ``fault``, ``kstop`` (B,) int64
    in/out: a lane with ``fault != 0`` on entry is skipped; one that faults here gets its
    code and the sample (within this call) at which it stopped, and its states are those
    at the fault, as the single run's.
    Lanes that run through keep ``fault = 0`` and get ``kstop = n``."""
    n = ref.shape[0]
    nb = z.shape[1]
    noisy = noise.shape[0] > 0  # (0, B): no measurement noise (adds 0.0, as the single run)
    n0, n1_, n2_, n3, n4 = num[0], num[1], num[2], num[3], num[4]
    d1_, d2_, d3, d4 = den[1], den[2], den[3], den[4]
    c0, c1, c2 = out_par[0], out_par[1], out_par[2]
    n1 = int(cp[P_N1, 0])
    n2 = int(cp[P_N2, 0])
    t0 = n1 + n2
    # working copies, split so that each loop over the lanes touches few arrays
    W = np.empty((n1, nb))
    Wi = np.empty((n2, nb))
    sg = np.empty((n1, nb))
    sgi = np.empty((n2, nb))
    ls = np.empty((N_LANE_STATE, nb))
    for i in range(nb):
        for j in range(n1):
            W[j, i] = cs[j, i]
            sg[j, i] = cs[t0 + S_EXTRA + j, i]
        for j in range(n2):
            Wi[j, i] = cs[n1 + j, i]
            sgi[j, i] = cs[2 * n1 + n2 + S_EXTRA + j, i]
        ls[L_Z0, i] = z[0, i]
        ls[L_Z1, i] = z[1, i]
        ls[L_Z2, i] = z[2, i]
        ls[L_Z3, i] = z[3, i]
        ls[L_LZ, i] = lz[i]
        ls[L_HP, i] = hs[0, i]
        ls[L_HL, i] = hs[1, i]
        for q in range(7):
            ls[L_ABS + q, i] = acc[q, i]
        ls[L_EPREV, i] = cs[t0 + S_EPREV, i]
        ls[L_DEDT, i] = cs[t0 + S_DEDT, i]
        ls[L_WNN, i] = cs[t0 + S_WNN, i]
        ls[L_RMAX, i] = cs[t0 + S_RMAX, i]
    alive = np.ones(nb, dtype=np.bool_)
    n_alive = nb
    for i in range(nb):
        if fault[i] != FAULT_NONE:
            alive[i] = False
            n_alive -= 1
            _reset(i, ls, W, Wi)
        else:
            kstop[i] = n
    z0 = ls[L_Z0]
    z1 = ls[L_Z1]
    z2 = ls[L_Z2]
    z3 = ls[L_Z3]
    lzw = ls[L_LZ]
    hpw = ls[L_HP]
    hlw = ls[L_HL]
    sabs = ls[L_ABS]
    ssq = ls[L_SQ]
    smax = ls[L_MAX]
    su2 = ls[L_U2]
    stv = ls[L_TV]
    uprev = ls[L_UP]
    cnt = ls[L_CNT]
    eprev = ls[L_EPREV]
    dedt = ls[L_DEDT]
    wnn = ls[L_WNN]
    rmax = ls[L_RMAX]
    y = np.empty(nb)
    e = np.empty(nb)
    rl = np.empty(nb)
    al = np.empty(nb)
    bl = np.empty(nb)
    r = np.empty(nb)
    u = np.empty(nb)
    wv = np.empty(nb)
    xl = np.empty(nb)
    cf = np.zeros(nb, dtype=np.int64)
    dg0 = np.empty(nb)
    dg1 = np.empty(nb)
    wk = [np.empty(nb) for _ in range(N_WORK)]
    x1n, x2n, xs, xn, scale, nn1 = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5]
    ee, rf, cw, ci, li, qv = wk[6], wk[7], wk[8], wk[9], wk[10], wk[11]
    nw, nwi = wk[12], wk[13]
    ac = np.empty((4, nb))
    none = np.empty(0)
    left = 0
    j = j0   # next column of the logs
    jb = 0   # samples in the block
    blk = np.empty((LOG_BLOCK, 5, nb))
    for k in range(n):
        if n_alive == 0:
            break
        for i in range(nb):
            y[i] = (c0 * z0[i] + c1) * z0[i] + c2
        nbad = 0
        for i in range(nb):
            nbad += 0 if abs(y[i]) <= 1.7976931348623157e308 else 1
        if nbad:
            for i in range(nb):
                if not np.isfinite(y[i]):
                    n_alive -= _stop(i, FAULT_POSITION, k, alive, fault, kstop, ls, W, Wi, sg,
                                     sgi, z, lz, hs, acc, cs, n1, n2, started)
                    y[i] = 0.0
            if n_alive == 0:
                break
        for i in range(nb):
            c = col[i]
            rl[i] = ref[k, c]
            al[i] = a[k, c]
            bl[i] = b[k, c]
        if hold[k]:
            for i in range(nb):
                hl = hlw[i]
                if hl == hl:
                    ym = hl
                else:
                    ym = y[i] + (noise[k, i] if noisy else 0.0)
                    if quant > 0.0:
                        ym = quant * np.floor(ym / quant + 0.5)
                hlw[i] = ym
        elif quant > 0.0:
            for i in range(nb):
                hlw[i] = quant * np.floor((y[i] + (noise[k, i] if noisy else 0.0)) / quant + 0.5)
        else:
            for i in range(nb):
                hlw[i] = y[i] + (noise[k, i] if noisy else 0.0)
        for i in range(nb):
            e[i] = rl[i] - hlw[i]
        for i in range(nb):
            r[i] = lb0 * e[i] + lzw[i]
        for i in range(nb):
            lzw[i] = lb1 * e[i] - la1 * r[i]
        nn_step_lanes(cp, started, W, Wi, sg, sgi, eprev, dedt, wnn, rmax, r, e, u,
                      cf, dg0, dg1, x1n, x2n, xs, xn, scale, nn1, ee, rf, cw, ci, li, qv,
                      nw, nwi, ac, none)
        started = True
        nbad = 0
        for i in range(nb):
            nbad += 0 if (cf[i] == FAULT_NONE and abs(u[i]) <= 1.7976931348623157e308) else 1
        if nbad:
            for i in range(nb):
                if cf[i] != FAULT_NONE or not np.isfinite(u[i]):
                    code = cf[i] if cf[i] != FAULT_NONE else FAULT_COMMAND
                    n_alive -= _stop(i, code, k, alive, fault, kstop, ls, W, Wi, sg, sgi, z,
                                     lz, hs, acc, cs, n1, n2, started)
                    u[i] = 0.0
            if n_alive == 0:
                break
        for i in range(nb):
            ui = u[i]
            if ui < u_lo:
                ui = u_lo
            elif ui > u_hi:
                ui = u_hi
            u[i] = ui
        if hyst > 0.0:
            for i in range(nb):
                uh = u[i]
                hp = hpw[i]
                if hp == hp:
                    uh = min(max(hp, u[i] - 0.5 * hyst), u[i] + 0.5 * hyst)
                hpw[i] = uh
                wv[i] = uh
        else:
            for i in range(nb):
                wv[i] = u[i]
        for i in range(nb):
            uh = wv[i]
            if uh < al[i]:
                wv[i] = uh - al[i]
            elif uh > bl[i]:
                wv[i] = uh - bl[i]
            else:
                wv[i] = 0.0
        for i in range(nb):
            xl[i] = n0 * wv[i] + z0[i]
        for i in range(nb):
            z0[i] = n1_ * wv[i] + z1[i] - d1_ * xl[i]
        for i in range(nb):
            z1[i] = n2_ * wv[i] + z2[i] - d2_ * xl[i]
        for i in range(nb):
            z2[i] = n3 * wv[i] + z3[i] - d3 * xl[i]
        for i in range(nb):
            z3[i] = n4 * wv[i] - d4 * xl[i]
        for i in range(nb):
            et = rl[i] - y[i]
            ae = abs(et)
            sabs[i] += ae
            ssq[i] += et * et
            if ae > smax[i]:
                smax[i] = ae
        for i in range(nb):
            su2[i] += u[i] * u[i]
        for i in range(nb):
            up = uprev[i]
            if up == up:
                stv[i] += abs(u[i] - up)
        for i in range(nb):
            uprev[i] = u[i]
        for i in range(nb):
            cnt[i] += 1.0
        if left == 0:
            # logged samples go to a sample-major block first (contiguous stores), which
            # is copied into the lane-major logs every LOG_BLOCK samples
            for i in range(nb):
                blk[jb, 0, i] = y[i]
                blk[jb, 1, i] = r[i]
                blk[jb, 2, i] = u[i]
                blk[jb, 3, i] = dg0[i]
                blk[jb, 4, i] = dg1[i]
            jb += 1
            if jb == LOG_BLOCK:
                _flush(blk, jb, j, log_y, log_r, log_u, log_d)
                j += jb
                jb = 0
            left = decim
        left -= 1
    _flush(blk, jb, j, log_y, log_r, log_u, log_d)
    for i in range(nb):
        if alive[i]:
            _store(i, ls, W, Wi, sg, sgi, z, lz, hs, acc, cs, n1, n2, started)
    return started
