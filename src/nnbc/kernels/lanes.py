"""The closed loop for ``B`` NN runs in lockstep (lanes), SIMD across runs.

Why: a single NN trajectory is latency-bound, a chain of short dependent steps per sample;
the CPU's vector units stay mostly idle (docs/performance.md).  Runs that differ only in
their seed (random initial weights, noise), and possibly in their reference and true zone
edges, share everything else, so ``B`` of them can advance together: every per-sample
stage becomes a loop over the lanes, which LLVM vectorises without reductions across lanes.

Each stage is the one of the single-run loop (:mod:`nnbc.kernels.loop`): the plant stages
of :mod:`nnbc.kernels.plant`, the sensor stages of :mod:`nnbc.kernels.sensor`,
:func:`~nnbc.kernels.lead.lead_tustin` and :func:`~nnbc.kernels.nn.nn_step_lanes` (the NN
stages), composed in the same order, so each lane's result equals the single run of its
seed by construction (tests/sim/test_lanes.py checks every field).

A lane that faults is frozen: its states at the fault are stored (the same states the
single run returns) and its working copy is reset to zeros, so it computes harmless
numbers until the call ends; it never restarts.

How the loops are written so that they vectorise: every per-lane state component is its
own array (LLVM does not vectorise a loop that writes one row of a 2-D array and reads
another at a run-time offset), each loop over the lanes touches few arrays (each pair
needs a run-time overlap check), and each dot product is accumulated in the pass that
produces its operands.  Only the paper's plant structure (continuous dead zone, order-4
linear block, quadratic output) and the rational tanh run here (``nnbc.sim.lanes``
decides which runs may).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from nnbc.kernels.codes import Fault
from nnbc.kernels.lead import lead_tustin
from nnbc.kernels.nn import (
    N_WORK,
    S_DEDT,
    S_EPREV,
    S_EXTRA,
    S_RMAX,
    S_STARTED,
    S_WNN,
    nn_step_lanes,
)
from nnbc.kernels.plant import eq1_dead_zone, eq2_last_row, eq2_output, eq2_row, eq3_quadratic
from nnbc.kernels.sensor import (
    accumulate_command,
    accumulate_error,
    clip_command,
    hysteresis_play,
    measure,
)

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
def closed_loop_lanes(inp, col, plant, ls, cp, nn, st, started, j0, logs, fault, kstop):
    """:func:`nnbc.kernels.loop.closed_loop` (paper plant structure, NN compensator) for
    ``B`` lanes.

    ``inp``: :class:`~nnbc.kernels.records.Inputs` with ``ref, a, b`` (n, R) (lane ``i``
    reads column ``col[i]``), ``noise`` (n, B) (or (0, B): none) and ``hold`` (n,),
    shared.  ``plant``, ``ls``, ``nn``: as for the single run (shared).  ``cp``
    (p_size, B): each lane's flat parameters.  ``st``: :class:`~nnbc.kernels.records.
    LoopState` with one column per lane (``z`` (4, B), ``lz`` (B,), ``hs`` (2, B), ``cs``
    (s_size, B), ``acc`` (7, B)); ``started``: whether the lanes have run before (all
    alike); ``logs``: lane-major (row ``i`` is lane ``i``'s log), written from column
    ``j0`` on.  ``fault``, ``kstop`` (B,) int64 in/out: a lane with ``fault != 0`` on
    entry is skipped; one that faults here gets its code and the sample (within this
    call) at which it stopped, and its states are those at the fault, as the single
    run's.  Lanes that run through keep ``fault = 0`` and get ``kstop = n``.  Returns
    ``started``."""
    ref = inp.ref
    a = inp.a
    b = inp.b
    noise = inp.noise
    hold = inp.hold
    z = st.z
    lz = st.lz
    hs = st.hs
    cs = st.cs
    acc = st.acc
    log_y, log_r, log_u, log_d = logs.y, logs.r, logs.u, logs.d
    quant = ls.quant
    hyst = ls.hyst
    u_lo = ls.u_lo
    u_hi = ls.u_hi
    decim = ls.decim
    lb0, lb1, la1 = ls.b0, ls.b1, ls.a1
    n = ref.shape[0]
    nb = z.shape[1]
    noisy = noise.shape[0] > 0  # (0, B): no measurement noise (adds 0.0, as the single run)
    num = plant.num
    den = plant.den
    out_par = plant.out_par
    n0, n1_, n2_, n3, n4 = num[0], num[1], num[2], num[3], num[4]
    d1_, d2_, d3, d4 = den[1], den[2], den[3], den[4]
    c0, c1, c2 = out_par[0], out_par[1], out_par[2]
    n1 = nn.n1
    n2 = nn.n2
    t0 = n1 + n2
    # working copies, split so that each loop over the lanes touches few arrays
    W = np.empty((n1, nb))
    Wi = np.empty((n2, nb))
    sg = np.empty((n1, nb))
    sgi = np.empty((n2, nb))
    lsw = np.empty((N_LANE_STATE, nb))
    for i in range(nb):
        for j in range(n1):
            W[j, i] = cs[j, i]
            sg[j, i] = cs[t0 + S_EXTRA + j, i]
        for j in range(n2):
            Wi[j, i] = cs[n1 + j, i]
            sgi[j, i] = cs[2 * n1 + n2 + S_EXTRA + j, i]
        lsw[L_Z0, i] = z[0, i]
        lsw[L_Z1, i] = z[1, i]
        lsw[L_Z2, i] = z[2, i]
        lsw[L_Z3, i] = z[3, i]
        lsw[L_LZ, i] = lz[i]
        lsw[L_HP, i] = hs[0, i]
        lsw[L_HL, i] = hs[1, i]
        for q in range(7):
            lsw[L_ABS + q, i] = acc[q, i]
        lsw[L_EPREV, i] = cs[t0 + S_EPREV, i]
        lsw[L_DEDT, i] = cs[t0 + S_DEDT, i]
        lsw[L_WNN, i] = cs[t0 + S_WNN, i]
        lsw[L_RMAX, i] = cs[t0 + S_RMAX, i]
    alive = np.ones(nb, dtype=np.bool_)
    n_alive = nb
    for i in range(nb):
        if fault[i] != Fault.NONE:
            alive[i] = False
            n_alive -= 1
            _reset(i, lsw, W, Wi)
        else:
            kstop[i] = n
    z0 = lsw[L_Z0]
    z1 = lsw[L_Z1]
    z2 = lsw[L_Z2]
    z3 = lsw[L_Z3]
    lzw = lsw[L_LZ]
    hpw = lsw[L_HP]
    hlw = lsw[L_HL]
    sabs = lsw[L_ABS]
    ssq = lsw[L_SQ]
    smax = lsw[L_MAX]
    su2 = lsw[L_U2]
    stv = lsw[L_TV]
    uprev = lsw[L_UP]
    cnt = lsw[L_CNT]
    eprev = lsw[L_EPREV]
    dedt = lsw[L_DEDT]
    wnn = lsw[L_WNN]
    rmax = lsw[L_RMAX]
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
        # 1. plant output, eq. (3)
        for i in range(nb):
            y[i] = eq3_quadratic(c0, c1, c2, z0[i])
        nbad = 0
        for i in range(nb):
            nbad += 0 if abs(y[i]) <= 1.7976931348623157e308 else 1
        if nbad:
            for i in range(nb):
                if not np.isfinite(y[i]):
                    n_alive -= _stop(i, Fault.POSITION, k, alive, fault, kstop, lsw, W, Wi,
                                     sg, sgi, z, lz, hs, acc, cs, n1, n2, started)
                    y[i] = 0.0
            if n_alive == 0:
                break
        for i in range(nb):
            c = col[i]
            rl[i] = ref[k, c]
            al[i] = a[k, c]
            bl[i] = b[k, c]
        # 2. measurement and error
        hk = hold[k]
        if noisy:
            for i in range(nb):
                hlw[i] = measure(y[i], noise[k, i], quant, hk, hlw[i])
        else:
            for i in range(nb):
                hlw[i] = measure(y[i], 0.0, quant, hk, hlw[i])
        for i in range(nb):
            e[i] = rl[i] - hlw[i]
        # 3. lead
        for i in range(nb):
            ri, zi = lead_tustin(lb0, lb1, la1, lzw[i], e[i])
            r[i] = ri
            lzw[i] = zi
        # 4. compensator, command limits
        nn_step_lanes(nn, cp, started, W, Wi, sg, sgi, eprev, dedt, wnn, rmax, r, e, u,
                      cf, dg0, dg1, x1n, x2n, xs, xn, scale, nn1, ee, rf, cw, ci, li, qv,
                      nw, nwi, ac, none)
        started = True
        nbad = 0
        for i in range(nb):
            nbad += 0 if (cf[i] == Fault.NONE and abs(u[i]) <= 1.7976931348623157e308) else 1
        if nbad:
            for i in range(nb):
                if cf[i] != Fault.NONE or not np.isfinite(u[i]):
                    code = cf[i] if cf[i] != Fault.NONE else Fault.COMMAND
                    n_alive -= _stop(i, code, k, alive, fault, kstop, lsw, W, Wi, sg, sgi, z,
                                     lz, hs, acc, cs, n1, n2, started)
                    u[i] = 0.0
            if n_alive == 0:
                break
        for i in range(nb):
            u[i] = clip_command(u[i], u_lo, u_hi)
        # 5. valve hysteresis, dead zone (eq. 1), linear block (eq. 2)
        if hyst > 0.0:
            for i in range(nb):
                uh = hysteresis_play(u[i], hpw[i], hyst)
                hpw[i] = uh
                wv[i] = uh
        else:
            for i in range(nb):
                wv[i] = u[i]
        for i in range(nb):
            wv[i] = eq1_dead_zone(wv[i], al[i], bl[i])
        for i in range(nb):
            xl[i] = eq2_output(n0, wv[i], z0[i])
        for i in range(nb):
            z0[i] = eq2_row(n1_, wv[i], z1[i], d1_, xl[i])
        for i in range(nb):
            z1[i] = eq2_row(n2_, wv[i], z2[i], d2_, xl[i])
        for i in range(nb):
            z2[i] = eq2_row(n3, wv[i], z3[i], d3, xl[i])
        for i in range(nb):
            z3[i] = eq2_last_row(n4, wv[i], d4, xl[i])
        # running metric sums (true error), logs
        for i in range(nb):
            sa, sq, sm = accumulate_error(rl[i] - y[i], sabs[i], ssq[i], smax[i])
            sabs[i] = sa
            ssq[i] = sq
            smax[i] = sm
        for i in range(nb):
            s2, sv = accumulate_command(u[i], uprev[i], su2[i], stv[i])
            su2[i] = s2
            stv[i] = sv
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
            _store(i, lsw, W, Wi, sg, sgi, z, lz, hs, acc, cs, n1, n2, started)
    return started
