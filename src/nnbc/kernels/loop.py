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

Each step is a stage defined once (``kernels.plant``: eqs. 1-3; ``kernels.sensor``;
``kernels.lead``; the compensator steps), composed here and, for many runs at once, in
``kernels.lanes``.  The arguments are named records (``kernels.records``); the states
(``LoopState``) are updated in place, so consecutive calls continue a run exactly.
Logging keeps every ``decim``-th sample; the running sums in ``acc`` are updated at every
sample, so the integral metrics are exact under decimation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from nnbc.kernels.classical import (
    constant_bias_step,
    lead_integral_step,
)
from nnbc.kernels.codes import Fault, InputNL, Kind, OutputNL
from nnbc.kernels.dispatch import comp_step
from nnbc.kernels.lead import lead_tustin
from nnbc.kernels.nn import nn_step
from nnbc.kernels.plant import (
    eq1_dead_zone,
    eq2_last_row,
    eq2_output,
    eq2_row,
    eq3_quadratic,
    input_nl,
    lin_step,
    output_nl,
)
from nnbc.kernels.sensor import (
    accumulate_command,
    accumulate_error,
    clip_command,
    hysteresis_play,
    measure,
)

#: Layout of the running-metrics accumulator ``LoopState.acc``.
ACC_ABS_E, ACC_SQ_E, ACC_MAX_E, ACC_SQ_U, ACC_TV_U, ACC_U_PREV, ACC_N = range(7)
ACC_SIZE = 7


@njit(cache=True)
def closed_loop(inp, plant, ls, cp, nn, st, logs):
    """Run the loop over the chunk ``inp`` (:class:`~nnbc.kernels.records.Inputs`);
    returns ``(fault, k)``: ``fault`` 0 and ``k = n`` on success, otherwise the fault code
    and the sample at which the run stopped (the logs before it are valid).

    ``plant``: :class:`~nnbc.kernels.records.PlantArrays`; ``ls``:
    :class:`~nnbc.kernels.records.LoopSettings`; ``cp``: the compensator's flat
    parameters; ``nn``: :class:`~nnbc.kernels.records.NNSettings` (read by the NN step
    only); ``st``: :class:`~nnbc.kernels.records.LoopState`; ``logs``:
    :class:`~nnbc.kernels.records.Logs` of this chunk.

    Speed (docs/performance.md): the running sums, the sensor and lead states live in
    local scalars for the whole call and are written back once at the end (also on a
    fault); logging uses a countdown instead of ``k % decim``; the classical compensator
    steps and the NN step are called directly (a predictable branch on ``kind``), the
    others through :func:`~nnbc.kernels.dispatch.comp_step`; the paper's plant structure
    (continuous dead zone, linear block of order four, quadratic output polynomial) runs with its
    coefficients and states in scalars, through the same stages as the general path, so
    the results are bit for bit those of the general path and of the plain-Python
    execution (``NUMBA_DISABLE_JIT=1``)."""
    # every field in a local: loop-invariant loads stay out of the loop
    ref, a, b, noise, hold = inp.ref, inp.a, inp.b, inp.noise, inp.hold
    log_y, log_r, log_u, log_d = logs.y, logs.r, logs.u, logs.d
    b0, b1, a1, u_lo, u_hi, decim = ls.b0, ls.b1, ls.a1, ls.u_lo, ls.u_hi, ls.decim
    n = ref.shape[0]
    diag = np.zeros(2)
    z = st.z
    num = plant.num
    den = plant.den
    out_par = plant.out_par
    nz = z.shape[0]
    fast = (nz == 4 and num.shape[0] == 5 and den.shape[0] == 5
            and plant.in_kind == InputNL.DEADZONE and plant.out_kind == OutputNL.POLY
            and out_par.shape[0] == 3)
    n0 = n1 = n2 = n3 = n4 = d1 = d2 = d3 = d4 = c0 = c1 = c2 = 0.0
    z0 = z1 = z2 = z3 = 0.0
    if fast:
        n0, n1, n2, n3, n4 = num[0], num[1], num[2], num[3], num[4]
        d1, d2, d3, d4 = den[1], den[2], den[3], den[4]
        c0, c1, c2 = out_par[0], out_par[1], out_par[2]
        z0, z1, z2, z3 = z[0], z[1], z[2], z[3]
    acc = st.acc
    s_abs = acc[ACC_ABS_E]
    s_sq = acc[ACC_SQ_E]
    s_max = acc[ACC_MAX_E]
    s_u2 = acc[ACC_SQ_U]
    s_tv = acc[ACC_TV_U]
    u_prev = acc[ACC_U_PREV]
    cnt = acc[ACC_N]
    h_play = st.hs[0]
    h_last = st.hs[1]
    lzs = st.lz[0]
    kind = ls.kind
    cs = st.cs
    quant = ls.quant
    hyst = ls.hyst
    fault = Fault.NONE
    k_stop = n
    left = 0  # samples until the next logged one
    j = 0
    for k in range(n):
        # 1. plant output, eq. (3)
        if fast:
            y = eq3_quadratic(c0, c1, c2, z0)
        else:
            y = output_nl(plant.out_kind, out_par, z[0])
        if not np.isfinite(y):
            fault = Fault.POSITION
            k_stop = k
            break
        # 2. measurement and error
        ym = measure(y, noise[k], quant, hold[k], h_last)
        h_last = ym
        e = ref[k] - ym
        # 3. lead
        r, lzs = lead_tustin(b0, b1, a1, lzs, e)
        # 4. compensator, command limits
        ak = a[k]
        bk = b[k]
        if kind == Kind.CONSTANT_BIAS:
            u, cf = constant_bias_step(cp, cs, r, e, ak, bk, diag)
        elif kind == Kind.LEAD_INTEGRAL:
            u, cf = lead_integral_step(cp, cs, r, e, ak, bk, diag)
        elif kind == Kind.NN:
            u, cf = nn_step(nn, cp, cs, r, e, diag)
        else:
            u, cf = comp_step(kind, cp, cs, r, e, ak, bk, diag)
        if cf != Fault.NONE:
            fault = cf
            k_stop = k
            break
        if not np.isfinite(u):
            fault = Fault.COMMAND
            k_stop = k
            break
        u = clip_command(u, u_lo, u_hi)
        # 5. valve hysteresis, dead zone (eq. 1), linear block (eq. 2)
        uh = u
        if hyst > 0.0:
            uh = hysteresis_play(u, h_play, hyst)
            h_play = uh
        if fast:
            w = eq1_dead_zone(uh, ak, bk)
            xl = eq2_output(n0, w, z0)
            z0 = eq2_row(n1, w, z1, d1, xl)
            z1 = eq2_row(n2, w, z2, d2, xl)
            z2 = eq2_row(n3, w, z3, d3, xl)
            z3 = eq2_last_row(n4, w, d4, xl)
        else:
            w = input_nl(plant.in_kind, plant.in_par, uh, ak, bk)
            lin_step(num, den, z, w)
        # running metric sums (true error), logs
        s_abs, s_sq, s_max = accumulate_error(ref[k] - y, s_abs, s_sq, s_max)
        s_u2, s_tv = accumulate_command(u, u_prev, s_u2, s_tv)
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
    acc[ACC_ABS_E] = s_abs
    acc[ACC_SQ_E] = s_sq
    acc[ACC_MAX_E] = s_max
    acc[ACC_SQ_U] = s_u2
    acc[ACC_TV_U] = s_tv
    acc[ACC_U_PREV] = u_prev
    acc[ACC_N] = cnt
    st.hs[0] = h_play
    st.hs[1] = h_last
    st.lz[0] = lzs
    return fault, k_stop
