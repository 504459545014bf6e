"""The compiled closed loop: lead controller + compensator + Hammerstein-Wiener plant.

One sample ``k`` (Ts = 1e-4 s), in this order:

1. the plant output ``y[k] = f_out(x[k])``, ``x[k] = z[0]``: the linear block is strictly
   proper (three samples of delay in eq. 2), so ``y[k]`` depends on past commands only;
2. the measurement ``y_m = y[k] + noise[k]`` (quantised to steps of ``quant`` if
   ``quant > 0``; held at its previous value where ``hold[k]`` is set: sensor dropout) and
   the error ``e = ref[k] - y_m``;
3. the lead output ``r[k]`` (Tustin, DF-II transposed);
4. the compensator step gives the command ``u[k]``, clipped to ``[u_lo, u_hi]``;
5. valve hysteresis (if ``hyst > 0``): a play operator of width ``hyst`` on the command,
   ``u_h = clip(u_h_prev, u - hyst/2, u + hyst/2)``, state ``hs[0]``; then the dead zone
   with this sample's true edges ``a[k], b[k]``, and the linear block advances with ``w[k]``.

Every array is local to the call; the states ``z`` (plant), ``lz`` (lead) and ``cs``
(compensator) are updated in place, so consecutive calls continue a run exactly.
Logging keeps every ``decim``-th sample; the running sums in ``acc`` are updated at every
sample, so the integral metrics are exact under decimation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from nnbc.kernels.classical import (
    FAULT_COMMAND,
    FAULT_NONE,
    FAULT_POSITION,
    KIND_CONSTANT_BIAS,
    KIND_LEAD_INTEGRAL,
    constant_bias_step,
    lead_integral_step,
)
from nnbc.kernels.dispatch import comp_step
from nnbc.kernels.plant import input_nl, lin_step, output_nl

# Layout of the running-metrics accumulator.
ACC_ABS_E, ACC_SQ_E, ACC_MAX_E, ACC_SQ_U, ACC_TV_U, ACC_U_PREV, ACC_N = range(7)
ACC_SIZE = 7


def new_accumulator() -> np.ndarray:
    acc = np.zeros(ACC_SIZE)
    acc[ACC_U_PREV] = np.nan
    return acc


def new_sensor_state() -> np.ndarray:
    """``hs``: [hysteresis play-operator output, last measurement]; NaN = none yet."""
    return np.full(2, np.nan)


@njit(cache=True)
def closed_loop(ref, a, b, noise, hold, quant, hyst, hs,
                in_kind, in_par, num, den, out_kind, out_par, z,
                lb0, lb1, la1, lz,
                kind, cp, cs,
                u_lo, u_hi, decim,
                log_y, log_r, log_u, log_d, acc):
    """Run the loop over ``ref``; returns ``(fault, k)``: ``fault`` 0 and ``k = len(ref)``
    on success, otherwise the fault code and the sample at which the run stopped (the
    logs before it are valid).

    Speed (see docs/performance.md): the running sums, the sensor and lead states live in
    local scalars for the whole call and are written back to ``acc``, ``hs``, ``lz`` once
    at the end (also on a fault); logging uses a countdown instead of ``k % decim`` (an
    integer division per sample); the classical compensator steps are called directly
    (inlined into the loop; a predictable branch on ``kind``), the others through
    :func:`compensators.comp_step`; the paper's plant structure (continuous dead zone,
    linear block of order four, quadratic output polynomial) runs with its coefficients
    and states in scalars.  Every floating-point operation is the one of the generic path,
    in the same order, so the results are bit for bit those of the plain-Python execution
    (``NUMBA_DISABLE_JIT=1``) and of the generic path."""
    n = ref.shape[0]
    diag = np.zeros(2)
    nz = z.shape[0]
    # The paper's structure: continuous dead zone, linear block of order 4 (num and den
    # padded to five coefficients), quadratic output polynomial.
    fast = (nz == 4 and num.shape[0] == 5 and den.shape[0] == 5 and in_kind == 1
            and out_kind == 1 and out_par.shape[0] == 3)
    n0 = n1 = n2 = n3 = n4 = d1 = d2 = d3 = d4 = c0 = c1 = c2 = 0.0
    z0 = z1 = z2 = z3 = 0.0
    if fast:
        n0, n1, n2, n3, n4 = num[0], num[1], num[2], num[3], num[4]
        d1, d2, d3, d4 = den[1], den[2], den[3], den[4]
        c0, c1, c2 = out_par[0], out_par[1], out_par[2]
        z0, z1, z2, z3 = z[0], z[1], z[2], z[3]
    # Running sums, sensor and lead states as locals.
    s_abs = acc[0]
    s_sq = acc[1]
    s_max = acc[2]
    s_u2 = acc[3]
    s_tv = acc[4]
    u_prev = acc[5]
    cnt = acc[6]
    h_play = hs[0]
    h_last = hs[1]
    lzs = lz[0]
    fault = FAULT_NONE
    k_stop = n
    left = 0  # samples until the next logged one
    j = 0
    for k in range(n):
        if fast:
            xk = z0
            # _horner(out_par, x) for three coefficients is (0*x + c0)*x + c1)*x + c2;
            # 0*x + c0 == c0 for every finite x, and a non-finite x faults either way.
            y = (c0 * xk + c1) * xk + c2
        else:
            y = output_nl(out_kind, out_par, z[0])
        if not np.isfinite(y):
            fault = FAULT_POSITION
            k_stop = k
            break
        if hold[k] and h_last == h_last:
            ym = h_last
        else:
            ym = y + noise[k]
            if quant > 0.0:
                ym = quant * np.floor(ym / quant + 0.5)
        h_last = ym
        e = ref[k] - ym
        # lead_step, inlined on the local state
        r = lb0 * e + lzs
        lzs = lb1 * e - la1 * r
        ak = a[k]
        bk = b[k]
        if kind == KIND_CONSTANT_BIAS:
            u, cf = constant_bias_step(cp, cs, r, e, ak, bk, diag)
        elif kind == KIND_LEAD_INTEGRAL:
            u, cf = lead_integral_step(cp, cs, r, e, ak, bk, diag)
        else:
            u, cf = comp_step(kind, cp, cs, r, e, ak, bk, diag)
        if cf != FAULT_NONE:
            fault = cf
            k_stop = k
            break
        if not np.isfinite(u):
            fault = FAULT_COMMAND
            k_stop = k
            break
        if u < u_lo:
            u = u_lo
        elif u > u_hi:
            u = u_hi
        uh = u
        if hyst > 0.0:
            if h_play == h_play:
                uh = min(max(h_play, u - 0.5 * hyst), u + 0.5 * hyst)
            h_play = uh
        if fast:
            if uh < ak:
                w = uh - ak
            elif uh > bk:
                w = uh - bk
            else:
                w = 0.0
            # lin_step for four states: x = num[0]*w + z[0], then the updates
            xl = n0 * w + z0
            z0 = n1 * w + z1 - d1 * xl
            z1 = n2 * w + z2 - d2 * xl
            z2 = n3 * w + z3 - d3 * xl
            z3 = n4 * w - d4 * xl
        else:
            w = input_nl(in_kind, in_par, uh, ak, bk)
            lin_step(num, den, z, w)
        et = ref[k] - y
        ae = abs(et)
        s_abs += ae
        s_sq += et * et
        if ae > s_max:
            s_max = ae
        s_u2 += u * u
        if u_prev == u_prev:  # not NaN: a previous command exists
            s_tv += abs(u - u_prev)
        u_prev = u
        cnt += 1.0
        if left == 0:
            log_y[j] = y
            log_r[j] = r
            log_u[j] = u
            log_d[j, 0] = diag[0]
            log_d[j, 1] = diag[1]
            j += 1
            left = decim
        left -= 1
    if fast:
        z[0] = z0
        z[1] = z1
        z[2] = z2
        z[3] = z3
    acc[0] = s_abs
    acc[1] = s_sq
    acc[2] = s_max
    acc[3] = s_u2
    acc[4] = s_tv
    acc[5] = u_prev
    acc[6] = cnt
    hs[0] = h_play
    hs[1] = h_last
    lz[0] = lzs
    return fault, k_stop
