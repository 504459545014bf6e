"""Compiled step of the NN bias compensators (paper Section III, eqs. 8-16)."""

from __future__ import annotations

import math

from numba import njit

from nnbc.kernels.classical import FAULT_NONE, FAULT_STATE, FAULT_WEIGHTS
from nnbc.kernels.fasttanh import layer1, layer1_small, layer2, layer2_small

KIND_NN = 2


LAW_PAPER = 0       # (15), (16) as printed, tau_hat = W^T sigma


LAW_SAT = 1         # (15), (16) as printed, tau_hat = x - W^T sigma (NN1: saturation part)


LAW_SELMIC = 2      # Selmic & Lewis (2000) laws with the filtered tracking error


LAW_TRACKING = 3    # NN2 driven by the filtered tracking error, NN1 as in LAW_SAT


# Header of the parameter array.
(P_LAW, P_N1, P_N2, P_S, P_T, P_K1, P_K2, P_TS, P_EPS1, P_EPSW, P_EPSDE, P_BIAS, P_SELF,
 P_DALPHA, P_LAM, P_WMAX, P_IN1, P_GAMMA, P_E0, P_DEW, P_MU, P_TANH, P_SMALL,
 P_SIGMA) = range(24)


HDR = 24


#: ``tanh`` option -> P_TANH code
TANH_MODES = {"fast": 0.0, "libm": 1.0}


# State after the weights (offsets relative to n1 + n2).
S_WNN, S_EPREV, S_DEDT, S_RMAX, S_STARTED = range(5)


S_EXTRA = 5


def layout(n1: int, n2: int) -> dict:
    """Offsets of the arrays inside ``p`` and ``s`` (for tests and plots)."""
    o = HDR
    return {"V": o, "v0": o + n1, "Vi0": o + 2 * n1, "Vi1": o + 2 * n1 + n2,
            "v0i": o + 2 * n1 + 2 * n2, "p_size": o + 2 * n1 + 3 * n2,
            "W": 0, "Wi": n1, "tail": n1 + n2, "sig": n1 + n2 + S_EXTRA,
            "sig_i": 2 * n1 + n2 + S_EXTRA, "s_size": 2 * (n1 + n2) + S_EXTRA}


@njit(cache=True, error_model="numpy", inline="always")
def _dot(x, ox, y, oy, n):
    """``sum_j x[ox + j] * y[oy + j]`` with four interleaved partial sums, combined as
    ``(s0 + s1) + (s2 + s3)``: a fixed order of IEEE operations (identical compiled and
    uncompiled) with four independent dependency chains instead of one."""
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    a3 = 0.0
    m = n - n % 4
    for j in range(0, m, 4):
        a0 += x[ox + j] * y[oy + j]
        a1 += x[ox + j + 1] * y[oy + j + 1]
        a2 += x[ox + j + 2] * y[oy + j + 2]
        a3 += x[ox + j + 3] * y[oy + j + 3]
    for j in range(m, n):
        a0 += x[ox + j] * y[oy + j]
    return (a0 + a1) + (a2 + a3)


@njit(cache=True, error_model="numpy")
def nn_step(p, s, r, e, a, b, diag):
    law = int(p[P_LAW])
    n1 = int(p[P_N1])
    n2 = int(p[P_N2])
    ts = p[P_TS]
    oV = HDR
    ov0 = HDR + n1
    oVi0 = HDR + 2 * n1
    oVi1 = oVi0 + n2
    ov0i = oVi1 + n2
    t0 = n1 + n2
    osg = t0 + S_EXTRA
    osi = osg + n1
    # 1. de/dt
    if s[t0 + S_STARTED] == 0.0:
        raw = 0.0
        s[t0 + S_STARTED] = 1.0
    else:
        raw = (e - s[t0 + S_EPREV]) / ts
    s[t0 + S_EPREV] = e
    dedt = s[t0 + S_DEDT] + p[P_DALPHA] * (raw - s[t0 + S_DEDT])
    s[t0 + S_DEDT] = dedt
    # 2. NN2 input, eq. (12), normalised
    x1 = r + s[t0 + S_WNN] if p[P_SELF] != 0.0 else r
    x1n = x1 / (abs(x1) + p[P_EPSW])
    x2n = dedt / (abs(dedt) + p[P_EPSDE])
    # 3. NN2 forward, eq. (11)
    fast = p[P_TANH] == 0.0
    small = p[P_SMALL] != 0.0
    if fast and small:  # every pre-activation below fasttanh.SMALL: same bits, less work
        layer2_small(p, oVi0, oVi1, ov0i, x1n, x2n, s, osi, n2)
    elif fast:  # nnbc.fasttanh, vectorised (see docs/performance.md)
        layer2(p, oVi0, oVi1, ov0i, x1n, x2n, s, osi, n2)
    else:  # the C library's tanh
        for j in range(n2):
            s[osi + j] = math.tanh(p[oVi0 + j] * x1n + p[oVi1 + j] * x2n + p[ov0i + j])
    wnn = _dot(s, n1, s, osi, n2)
    s[t0 + S_WNN] = wnn
    # 4. command, eq. (14)
    c = p[P_BIAS]
    u = r + c + wnn
    # 5. NN1 forward, eq. (9)
    x = r + wnn if p[P_IN1] == 0.0 else u
    rmax = max(s[t0 + S_RMAX], abs(x))
    s[t0 + S_RMAX] = rmax
    scale = rmax + p[P_EPS1]
    xn = x / scale
    if fast and small:
        layer1_small(p, oV, ov0, xn, s, osg, n1)
    elif fast:
        layer1(p, oV, ov0, xn, s, osg, n1)
    else:
        for j in range(n1):
            s[osg + j] = math.tanh(p[oV + j] * xn + p[ov0 + j])
    nn1 = _dot(s, 0, s, osg, n1)
    tau_hat = nn1 if law == LAW_PAPER else x - nn1
    E = r - tau_hat
    if law == LAW_TRACKING:
        ee = e / p[P_E0]
        rf = (p[P_DEW] * dedt + e) / (1.0 + ee * ee)
    else:
        rf = dedt + p[P_LAM] * e
    arf = abs(rf)
    # 6. tuning laws, forward Euler (elementwise updates: one loop per law, no branch
    #    inside, so they vectorise)
    S = p[P_S]
    T = p[P_T]
    k1 = p[P_K1]
    k2 = p[P_K2]
    if law == LAW_SELMIC:
        # NN1's slope estimate d tau_hat / dx (uses the weights before the update)
        slope = 0.0
        for j in range(n1):
            sg = s[osg + j]
            slope += s[j] * (1.0 - sg * sg) * p[oV + j]
        slope /= scale
        wi_norm = math.sqrt(_dot(s, n1, s, n1, n2))
        cw = -S * wnn * rf / scale
        lw = k1 * S * arf
        for j in range(n1):
            sg = s[osg + j]
            s[j] = s[j] + ts * (cw * ((1.0 - sg * sg) * p[oV + j]) - lw * s[j])
        ci = T * rf * slope
        li = k1 * T * arf + k2 * T * arf * wi_norm
        for j in range(n2):
            wij = s[n1 + j]
            s[n1 + j] = wij + ts * (ci * s[osi + j] - li * wij)
    else:
        cw = -S * E
        lw = k1 * S
        for j in range(n1):
            s[j] = s[j] + ts * (cw * s[osg + j] - lw * s[j])
        if law == LAW_TRACKING:
            ci = p[P_GAMMA] / (_dot(s, osi, s, osi, n2) + p[P_MU]) * rf
            li = k2 * T * arf + p[P_SIGMA]  # + 0.0 (default): the same bits
        else:
            ci = T * E
            li = k2 * T
        for j in range(n2):
            wij = s[n1 + j]
            s[n1 + j] = wij + ts * (ci * s[osi + j] - li * wij)
    nw = _dot(s, 0, s, 0, n1)
    nwi = _dot(s, n1, s, n1, n2)
    diag[0] = u - r
    diag[1] = tau_hat
    if not (math.isfinite(nw) and math.isfinite(nwi) and math.isfinite(u)
            and math.isfinite(dedt)):
        return u, FAULT_STATE
    wmax2 = p[P_WMAX] * p[P_WMAX]
    if nw > wmax2 or nwi > wmax2:
        return u, FAULT_WEIGHTS
    return u, FAULT_NONE
