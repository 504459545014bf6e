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

from .compensators import FAULT_COMMAND, FAULT_NONE, FAULT_POSITION, comp_step
from .controllers import lead_step
from .plant import input_nl, lin_step, output_nl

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
    logs before it are valid)."""
    n = ref.shape[0]
    diag = np.zeros(2)
    for k in range(n):
        y = output_nl(out_kind, out_par, z[0])
        if not np.isfinite(y):
            return FAULT_POSITION, k
        if hold[k] and hs[1] == hs[1]:
            ym = hs[1]
        else:
            ym = y + noise[k]
            if quant > 0.0:
                ym = quant * np.floor(ym / quant + 0.5)
        hs[1] = ym
        e = ref[k] - ym
        r = lead_step(lb0, lb1, la1, lz, e)
        u, fault = comp_step(kind, cp, cs, r, e, a[k], b[k], diag)
        if fault != FAULT_NONE:
            return fault, k
        if not np.isfinite(u):
            return FAULT_COMMAND, k
        if u < u_lo:
            u = u_lo
        elif u > u_hi:
            u = u_hi
        uh = u
        if hyst > 0.0:
            if hs[0] == hs[0]:
                uh = min(max(hs[0], u - 0.5 * hyst), u + 0.5 * hyst)
            hs[0] = uh
        w = input_nl(in_kind, in_par, uh, a[k], b[k])
        lin_step(num, den, z, w)
        et = ref[k] - y
        ae = abs(et)
        acc[0] += ae
        acc[1] += et * et
        if ae > acc[2]:
            acc[2] = ae
        acc[3] += u * u
        if acc[5] == acc[5]:  # not NaN: a previous command exists
            acc[4] += abs(u - acc[5])
        acc[5] = u
        acc[6] += 1.0
        if k % decim == 0:
            j = k // decim
            log_y[j] = y
            log_r[j] = r
            log_u[j] = u
            log_d[j, 0] = diag[0]
            log_d[j, 1] = diag[1]
    return FAULT_NONE, n
