"""The NN bias compensators (paper Section III, eqs. 8-16): each stage once.

Every element-wise stage of the compensator is a small compiled function, inlined where
it is used and named after the paper's equation (or, for the corrected laws, after what
it computes).  :func:`nn_step` (one run) and :func:`nn_step_lanes` (``B`` runs in
lockstep, SIMD across runs) are both compositions of these stages, in the same order;
only the iteration differs (over hidden units in one, over lanes and units in the other),
so a lane's numbers are those of the single run by construction.

Per sample, in this order (``c`` is the constant bias kept in the command, 0 if
``keep_bias`` is false; settings are the fields of :class:`~nnbc.kernels.records.NNSettings`):

1. :func:`de_dt`: backward difference ``(e - e_prev)/Ts``, low-passed (``de_alpha``);
2. :func:`eq12_first_input`, :func:`eq12_normalise`: NN2's input, eq. (12),
   ``w = [r + w_NN_prev, de/dt]``, each component normalised ``w / (|w| + eps)``;
3. :func:`eq11_preactivation`: NN2, eq. (11), ``sigma_i = tanh(Vi^T w + v0i)``,
   ``w_NN = Wi^T sigma_i`` (:func:`dot_slot`, :func:`combine4`: a dot product in a fixed
   order of four partial sums);
4. :func:`eq14_command`: ``u = r + c + w_NN``;
5. :func:`eq9_input`, :func:`eq9_normalise`, :func:`eq9_preactivation`,
   :func:`eq9_tau_hat`: NN1, eq. (9), input normalised by its running maximum,
   ``tau_hat = W^T sigma`` (printed law) or ``x - W^T sigma`` (NN1 models the
   saturation part);
6. :func:`learning_signal` and the gains of the tuning laws, eqs. (15) and (16)
   (:func:`eq15_gains`, :func:`eq15_gains_selmic`, :func:`eq16_gains`,
   :func:`eq16_gains_tracking`, :func:`eq16_gains_selmic`), then the forward-Euler update
   of every weight, :func:`euler_update` (the weights used at sample k are those of
   sample k);
7. :func:`nn_fault`: non-finite state, or a weight norm beyond ``w_bound``.

Memory layout.  Parameters ``p`` (flat): the :data:`~nnbc.kernels.records.NN_HEADER`
settings, then ``V[n1], v0[n1], Vi0[n2], Vi1[n2], v0i[n2]`` (the fixed first layers;
``Vi0`` multiplies NN2's first input, ``Vi1`` de/dt).  State ``s`` (flat): ``W[n1],
Wi[n2]``, five scalars (``S_WNN, S_EPREV, S_DEDT, S_RMAX, S_STARTED``), then the hidden
outputs ``sigma[n1], sigma_i[n2]``.  The kernels read the settings from the
:class:`~nnbc.kernels.records.NNSettings` record, the arrays at :func:`layout`'s offsets.
"""

from __future__ import annotations

import math

from numba import njit

from nnbc.kernels.codes import Fault, Law, Tanh
from nnbc.kernels.fasttanh import tanh, tanh_small
from nnbc.kernels.records import NN_HEADER, NNSettings, slots

#: Slots of the settings in the flat parameter array's header (``p[NP.n1]``).
NP = slots(NNSettings)
HDR = len(NN_HEADER)
#: ``tanh`` option -> NNSettings.tanh code
TANH_MODES = {t.spelled: float(t) for t in Tanh}

#: The scalars of the state after the weights (offsets relative to n1 + n2).
S_WNN, S_EPREV, S_DEDT, S_RMAX, S_STARTED = range(5)
S_EXTRA = 5


@njit(cache=True, inline="always")
def param_offsets(n1, n2):
    """Offsets of ``V, v0, Vi0, Vi1, v0i`` in the flat parameter array."""
    return HDR, HDR + n1, HDR + 2 * n1, HDR + 2 * n1 + n2, HDR + 2 * n1 + 2 * n2


def layout(n1: int, n2: int) -> dict:
    """Offsets of the arrays inside ``p`` and ``s``."""
    oV, ov0, oVi0, oVi1, ov0i = getattr(param_offsets, "py_func", param_offsets)(n1, n2)
    return {"V": oV, "v0": ov0, "Vi0": oVi0, "Vi1": oVi1,
            "v0i": ov0i, "p_size": ov0i + n2,
            "W": 0, "Wi": n1, "tail": n1 + n2, "sig": n1 + n2 + S_EXTRA,
            "sig_i": 2 * n1 + n2 + S_EXTRA, "s_size": 2 * (n1 + n2) + S_EXTRA}


# ============================================================================ stages
@njit(cache=True, error_model="numpy", inline="always")
def de_dt(e, e_prev, dedt_prev, started, alpha, ts):
    """de/dt for NN2's input, eq. (12): backward difference (0 on the first sample),
    low-passed by first-order backward Euler, ``alpha = wc Ts / (1 + wc Ts)``."""
    raw = (e - e_prev) / ts if started else 0.0
    return dedt_prev + alpha * (raw - dedt_prev)


@njit(cache=True, error_model="numpy", inline="always")
def eq12_first_input(r, wnn_prev, self_ref):
    """Eq. (12): NN2's first input, ``r + w_NN`` (the previous sample's ``w_NN``), or
    ``r`` (``self_ref`` false)."""
    return r + wnn_prev if self_ref else r


@njit(cache=True, error_model="numpy", inline="always")
def eq12_normalise(x, eps):
    """Section III.B: NN2's input normalisation ``w / (|w| + eps)``, per component."""
    return x / (abs(x) + eps)


@njit(cache=True, error_model="numpy", inline="always")
def eq11_preactivation(vi0, vi1, v0i, x1n, x2n):
    """Eq. (11): one hidden unit's pre-activation ``Vi^T w + v0i`` of NN2."""
    return vi0 * x1n + vi1 * x2n + v0i


@njit(cache=True, error_model="numpy", inline="always")
def eq14_command(r, bias, wnn):
    """Eq. (14): the EHSV command ``u = r + w_NN`` (plus the constant bias kept)."""
    return r + bias + wnn


@njit(cache=True, error_model="numpy", inline="always")
def eq9_input(r, wnn, u, command):
    """Eq. (9): NN1's input before normalisation, ``r + w_NN`` or the command ``u``."""
    return u if command else r + wnn


@njit(cache=True, error_model="numpy", inline="always")
def eq9_normalise(x, rmax_prev, eps1):
    """Eq. (9): the running maximum of ``|x|`` and the scale ``max|x| + eps``; NN1's input
    is ``x / scale``.  Returns ``(rmax, scale)``."""
    rmax = max(rmax_prev, abs(x))
    return rmax, rmax + eps1


@njit(cache=True, error_model="numpy", inline="always")
def eq9_preactivation(v, v0, xn):
    """Eq. (9): one hidden unit's pre-activation ``V^T u + v0`` of NN1."""
    return v * xn + v0


@njit(cache=True, error_model="numpy", inline="always")
def eq9_tau_hat(law, x, nn1):
    """Eq. (9): ``tau_hat = W^T sigma`` (printed law) or ``x - W^T sigma`` (NN1 models
    the saturation part ``x - D(x)``, the reading under which (15) is a descent)."""
    return nn1 if law == Law.PAPER else x - nn1


@njit(cache=True, error_model="numpy", inline="always")
def learning_signal(law, e, dedt, e0, de_weight, lam):
    """The filtered tracking error of the corrected laws: ``(w de/dt + e) / (1 +
    (e/e0)^2)`` (tracking law: gated near rest) or Selmic & Lewis' ``de/dt + Lambda e``."""
    if law == Law.TRACKING:
        q = e / e0
        return (de_weight * dedt + e) / (1.0 + q * q)
    return dedt + lam * e


@njit(cache=True, error_model="numpy", inline="always")
def eq15_gains(S, k1, E):
    """Eq. (15) as printed, ``dW = -S sigma E - k1 S W``: ``(-S E, k1 S)``."""
    return -S * E, k1 * S


@njit(cache=True, error_model="numpy", inline="always")
def eq15_gains_selmic(S, k1, wnn, rf, scale):
    """Selmic & Lewis' NN1 law, ``dW = -S sigma' V w_NN r - k1 S |r| W``: the factor and
    the leakage (per unit, the basis is :func:`selmic_basis`)."""
    return -S * wnn * rf / scale, k1 * S * abs(rf)


@njit(cache=True, error_model="numpy", inline="always")
def selmic_basis(sg, v):
    """``sigma'(V x) V`` of one hidden unit (tanh' = 1 - tanh^2)."""
    return (1.0 - sg * sg) * v


@njit(cache=True, error_model="numpy", inline="always")
def selmic_slope_term(w, sg, v):
    """One unit's share of NN1's slope estimate ``d tau_hat / dx = sum W sigma' V``."""
    return w * (1.0 - sg * sg) * v


@njit(cache=True, error_model="numpy", inline="always")
def eq16_gains(T, k2, E):
    """Eq. (16) as printed, ``dWi = T sigma_i E - k2 T Wi``: ``(T E, k2 T)``."""
    return T * E, k2 * T


@njit(cache=True, error_model="numpy", inline="always")
def eq16_gains_tracking(gamma, sq, mu, rf, k2, T, sigma):
    """The tracking law for NN2 (docs/compensator.md): ``dWi = gamma sigma_i rf /
    (|sigma_i|^2 + mu) - (k2 T |rf| + sigma) Wi``; ``sq = |sigma_i|^2``."""
    return gamma / (sq + mu) * rf, k2 * T * abs(rf) + sigma


@njit(cache=True, error_model="numpy", inline="always")
def eq16_gains_selmic(T, k1, k2, rf, slope, wi_norm):
    """Selmic & Lewis' NN2 law, ``dWi = T sigma_i r slope - k1 T |r| Wi - k2 T |r| |Wi| Wi``."""
    arf = abs(rf)
    return T * rf * slope, k1 * T * arf + k2 * T * arf * wi_norm


@njit(cache=True, error_model="numpy", inline="always")
def euler_update(w, c, basis, leak, ts):
    """Eqs. (15)-(16) integrated by forward Euler at Ts: ``w + Ts (c basis - leak w)``."""
    return w + ts * (c * basis - leak * w)


@njit(cache=True, error_model="numpy", inline="always")
def nn_fault(nw, nwi, u, dedt, w_bound):
    """The fault code after a sample: non-finite state, or ``|W|`` or ``|Wi|`` beyond
    ``w_bound`` (``nw``, ``nwi`` are squared norms)."""
    if not (math.isfinite(nw) and math.isfinite(nwi) and math.isfinite(u)
            and math.isfinite(dedt)):
        return Fault.STATE
    wmax2 = w_bound * w_bound
    if nw > wmax2 or nwi > wmax2:
        return Fault.WEIGHTS
    return Fault.NONE


@njit(cache=True, error_model="numpy", inline="always")
def dot_slot(j, m):
    """Which of the four partial sums of a dot product term ``j`` goes to (``m``: the
    length rounded down to a multiple of four; the rest go to sum 0, in order)."""
    return j & 3 if j < m else 0


@njit(cache=True, error_model="numpy", inline="always")
def combine4(a0, a1, a2, a3):
    """The four partial sums of a dot product, combined as ``(a0 + a1) + (a2 + a3)``."""
    return (a0 + a1) + (a2 + a3)


@njit(cache=True, error_model="numpy", inline="always")
def _dot(x, ox, y, oy, n):
    """``sum_j x[ox + j] * y[oy + j]`` in the order of :func:`dot_slot` and
    :func:`combine4` (four independent dependency chains instead of one)."""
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
    return combine4(a0, a1, a2, a3)


# ======================================================================= one run
@njit(cache=True, error_model="numpy")
def _nn2_hidden(n, tanh_mode, small, p, ow1, ow2, ob, x1n, x2n, s, oo):
    """NN2's hidden layer, eq. (11): ``s[oo + j] = tanh(pre_j)`` with the tanh of
    ``nn.tanh`` (``small``: every pre-activation is known to be in the rational branch,
    the same bits at a tenth of the work)."""
    if tanh_mode == Tanh.FAST and small:
        for j in range(n):
            s[oo + j] = tanh_small(eq11_preactivation(p[ow1 + j], p[ow2 + j], p[ob + j],
                                                      x1n, x2n))
    elif tanh_mode == Tanh.FAST:
        for j in range(n):
            s[oo + j] = tanh(eq11_preactivation(p[ow1 + j], p[ow2 + j], p[ob + j], x1n, x2n))
    else:
        for j in range(n):
            s[oo + j] = math.tanh(eq11_preactivation(p[ow1 + j], p[ow2 + j], p[ob + j],
                                                     x1n, x2n))


@njit(cache=True, error_model="numpy")
def _nn1_hidden(n, tanh_mode, small, p, ow, ob, xn, s, oo):
    """NN1's hidden layer, eq. (9) (tanh as in :func:`_nn2_hidden`)."""
    if tanh_mode == Tanh.FAST and small:
        for j in range(n):
            s[oo + j] = tanh_small(eq9_preactivation(p[ow + j], p[ob + j], xn))
    elif tanh_mode == Tanh.FAST:
        for j in range(n):
            s[oo + j] = tanh(eq9_preactivation(p[ow + j], p[ob + j], xn))
    else:
        for j in range(n):
            s[oo + j] = math.tanh(eq9_preactivation(p[ow + j], p[ob + j], xn))


@njit(cache=True, error_model="numpy")
def nn_step(nn, p, s, r, e, diag):
    """One sample of an NN compensator (the stages above, in order): updates the state
    ``s`` in place, writes ``diag = (u - r, tau_hat)`` and returns ``(u, fault)``.

    ``nn``: :class:`~nnbc.kernels.records.NNSettings`; ``p``: the flat parameter array
    (the fixed first layers are read from it); ``r``: the lead output; ``e``: the
    measured tracking error."""
    law = nn.law
    n1 = nn.n1
    n2 = nn.n2
    ts = nn.ts
    oV, ov0, oVi0, oVi1, ov0i = param_offsets(n1, n2)
    t0 = n1 + n2
    osg = t0 + S_EXTRA
    osi = osg + n1
    # 1. de/dt
    started = s[t0 + S_STARTED] != 0.0
    s[t0 + S_STARTED] = 1.0
    dedt = de_dt(e, s[t0 + S_EPREV], s[t0 + S_DEDT], started, nn.de_alpha, ts)
    s[t0 + S_EPREV] = e
    s[t0 + S_DEDT] = dedt
    # 2. NN2 input, eq. (12), normalised
    x1n = eq12_normalise(eq12_first_input(r, s[t0 + S_WNN], nn.self_ref), nn.eps_w)
    x2n = eq12_normalise(dedt, nn.eps_de)
    # 3. NN2 forward, eq. (11)
    _nn2_hidden(n2, nn.tanh, nn.small, p, oVi0, oVi1, ov0i, x1n, x2n, s, osi)
    wnn = _dot(s, n1, s, osi, n2)
    s[t0 + S_WNN] = wnn
    # 4. command, eq. (14)
    u = eq14_command(r, nn.bias, wnn)
    # 5. NN1 forward, eq. (9)
    x = eq9_input(r, wnn, u, nn.nn1_command)
    rmax, scale = eq9_normalise(x, s[t0 + S_RMAX], nn.eps1)
    s[t0 + S_RMAX] = rmax
    _nn1_hidden(n1, nn.tanh, nn.small, p, oV, ov0, x / scale, s, osg)
    nn1 = _dot(s, 0, s, osg, n1)
    tau_hat = eq9_tau_hat(law, x, nn1)
    E = r - tau_hat
    rf = learning_signal(law, e, dedt, nn.e0, nn.de_weight, nn.lam)
    # 6. tuning laws, forward Euler (one loop per law, no branch inside: they vectorise)
    if law == Law.SELMIC:
        slope = 0.0  # NN1's slope estimate (the weights before the update)
        for j in range(n1):
            slope += selmic_slope_term(s[j], s[osg + j], p[oV + j])
        slope /= scale
        wi_norm = math.sqrt(_dot(s, n1, s, n1, n2))
        cw, lw = eq15_gains_selmic(nn.S, nn.k1, wnn, rf, scale)
        for j in range(n1):
            s[j] = euler_update(s[j], cw, selmic_basis(s[osg + j], p[oV + j]), lw, ts)
        ci, li = eq16_gains_selmic(nn.T, nn.k1, nn.k2, rf, slope, wi_norm)
    else:
        cw, lw = eq15_gains(nn.S, nn.k1, E)
        for j in range(n1):
            s[j] = euler_update(s[j], cw, s[osg + j], lw, ts)
        if law == Law.TRACKING:
            ci, li = eq16_gains_tracking(nn.gamma, _dot(s, osi, s, osi, n2), nn.mu, rf,
                                         nn.k2, nn.T, nn.sigma)
        else:
            ci, li = eq16_gains(nn.T, nn.k2, E)
    for j in range(n2):
        s[n1 + j] = euler_update(s[n1 + j], ci, s[osi + j], li, ts)
    diag[0] = u - r
    diag[1] = tau_hat
    return u, nn_fault(_dot(s, 0, s, 0, n1), _dot(s, n1, s, n1, n2), u, dedt, nn.w_bound)


# ========================================================================= lanes
@njit(cache=True, error_model="numpy", inline="always")
def _zero4(ac):
    """Clear the four partial sums of every lane (the order of :func:`dot_slot`)."""
    for q in range(4):
        for i in range(ac.shape[1]):
            ac[q, i] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _combine4(ac, out):
    """Each lane's dot product from its four partial sums (:func:`combine4`)."""
    for i in range(out.shape[0]):
        out[i] = combine4(ac[0, i], ac[1, i], ac[2, i], ac[3, i])


@njit(cache=True, error_model="numpy")
def _nn1_hidden_lanes(p, ow, ob, xn, out, w, n, ac, res):
    """NN1's hidden layer for every lane (the rational tanh: lanes run only when every
    pre-activation is small) and, in the same pass, ``res = W^T sigma``."""
    nb = xn.shape[0]
    _zero4(ac)
    m = n - n % 4
    for j in range(n):
        q = dot_slot(j, m)
        for i in range(nb):
            v = tanh_small(eq9_preactivation(p[ow + j, i], p[ob + j, i], xn[i]))
            out[j, i] = v
            ac[q, i] += w[j, i] * v
    _combine4(ac, res)


@njit(cache=True, error_model="numpy")
def _nn2_hidden_lanes(p, ow1, ow2, ob, x1, x2, out, w, n, ac, res):
    """NN2's hidden layer for every lane and, in the same pass, ``res = Wi^T sigma_i``."""
    nb = x1.shape[0]
    _zero4(ac)
    m = n - n % 4
    for j in range(n):
        q = dot_slot(j, m)
        for i in range(nb):
            v = tanh_small(eq11_preactivation(p[ow1 + j, i], p[ow2 + j, i], p[ob + j, i],
                                              x1[i], x2[i]))
            out[j, i] = v
            ac[q, i] += w[j, i] * v
    _combine4(ac, res)


@njit(cache=True, error_model="numpy")
def _sq_dot_lanes(x, n, ac, res):
    """``res = x^T x`` over rows ``j < n``, per lane."""
    nb = res.shape[0]
    _zero4(ac)
    m = n - n % 4
    for j in range(n):
        q = dot_slot(j, m)
        for i in range(nb):
            v = x[j, i]
            ac[q, i] += v * v
    _combine4(ac, res)


@njit(cache=True, error_model="numpy")
def _update_lanes(w, basis, c, leak, leak_const, ts, n, ac, res):
    """:func:`euler_update` of every weight of every lane (``leak`` per lane, or the
    constant ``leak_const`` if ``leak`` is empty) and, in the same pass, the squared
    norm ``res = w^T w`` of the updated weights."""
    nb = res.shape[0]
    _zero4(ac)
    m = n - n % 4
    if leak.shape[0] == 0:
        for j in range(n):
            q = dot_slot(j, m)
            for i in range(nb):
                v = euler_update(w[j, i], c[i], basis[j, i], leak_const, ts)
                w[j, i] = v
                ac[q, i] += v * v
    else:
        for j in range(n):
            q = dot_slot(j, m)
            for i in range(nb):
                v = euler_update(w[j, i], c[i], basis[j, i], leak[i], ts)
                w[j, i] = v
                ac[q, i] += v * v
    _combine4(ac, res)


#: Work arrays (one per lane each) of :func:`nn_step_lanes`.
N_WORK = 14


@njit(cache=True, error_model="numpy")
def nn_step_lanes(nn, p, started, W, Wi, sg, sgi, eprev, dedt, wnn, rmax,
                  r, e, u, cf, d0, d1,
                  x1n, x2n, xs, xn, scale, nn1, ee, rf, cw, ci, li, q, nw, nwi, ac, none):
    """:func:`nn_step` for every lane ``i``: the same stages in the same order.

    ``nn``: the settings (shared by the lanes); ``p`` (p_size, B): column ``i`` is lane
    ``i``'s flat parameter vector (its first layers); ``started``: whether a previous
    sample exists (the same for every lane).  State, updated in place: ``W`` (n1, B),
    ``Wi`` (n2, B), ``sg`` (n1, B), ``sgi`` (n2, B) (hidden outputs), ``eprev``,
    ``dedt``, ``wnn`` (the previous, then this sample's NN2 output), ``rmax`` (B,).  In:
    ``r, e``; out: ``u``, ``cf`` (fault code), ``d0 = u - r``, ``d1 = tau_hat``.  The rest
    is work space, one array each, so that every loop over the lanes touches few arrays
    and vectorises; ``ac`` (4, B) holds the partial sums of the dot products, which are
    accumulated in the passes that produce their operands; ``none`` is an empty array.
    Every lane uses the rational tanh (lanes run only when all pre-activations are
    small)."""
    nb = r.shape[0]
    law = nn.law
    n1 = nn.n1
    n2 = nn.n2
    ts = nn.ts
    oV, ov0, oVi0, oVi1, ov0i = param_offsets(n1, n2)
    # 1. de/dt
    for i in range(nb):
        dedt[i] = de_dt(e[i], eprev[i], dedt[i], started, nn.de_alpha, ts)
    for i in range(nb):
        eprev[i] = e[i]
    # 2. NN2 input, normalised
    for i in range(nb):
        x1n[i] = eq12_normalise(eq12_first_input(r[i], wnn[i], nn.self_ref), nn.eps_w)
    for i in range(nb):
        x2n[i] = eq12_normalise(dedt[i], nn.eps_de)
    # 3. NN2 forward and w_NN
    _nn2_hidden_lanes(p, oVi0, oVi1, ov0i, x1n, x2n, sgi, Wi, n2, ac, wnn)
    # 4. command; 5. NN1 forward
    for i in range(nb):
        u[i] = eq14_command(r[i], nn.bias, wnn[i])
    for i in range(nb):
        xs[i] = eq9_input(r[i], wnn[i], u[i], nn.nn1_command)
    for i in range(nb):
        rm, sc = eq9_normalise(xs[i], rmax[i], nn.eps1)
        rmax[i] = rm
        scale[i] = sc
    for i in range(nb):
        xn[i] = xs[i] / scale[i]
    _nn1_hidden_lanes(p, oV, ov0, xn, sg, W, n1, ac, nn1)
    for i in range(nb):
        d1[i] = eq9_tau_hat(law, xs[i], nn1[i])
    for i in range(nb):
        ee[i] = r[i] - d1[i]          # E
    for i in range(nb):
        d0[i] = u[i] - r[i]
    for i in range(nb):
        rf[i] = learning_signal(law, e[i], dedt[i], nn.e0, nn.de_weight, nn.lam)
    # 6. tuning laws (each weight update also accumulates the new squared norm)
    if law == Law.SELMIC:
        for i in range(nb):
            q[i] = 0.0
        for j in range(n1):
            for i in range(nb):
                q[i] += selmic_slope_term(W[j, i], sg[j, i], p[oV + j, i])
        for i in range(nb):
            q[i] /= scale[i]          # slope
        _sq_dot_lanes(Wi, n2, ac, nwi)      # |Wi|^2 before the update
        for i in range(nb):
            c, lk = eq15_gains_selmic(nn.S, nn.k1, wnn[i], rf[i], scale[i])
            cw[i] = c
            li[i] = lk
        _zero4(ac)
        m1 = n1 - n1 % 4
        for j in range(n1):
            qj = dot_slot(j, m1)
            for i in range(nb):
                v = euler_update(W[j, i], cw[i], selmic_basis(sg[j, i], p[oV + j, i]),
                                 li[i], ts)
                W[j, i] = v
                ac[qj, i] += v * v
        _combine4(ac, nw)
        for i in range(nb):
            c, lk = eq16_gains_selmic(nn.T, nn.k1, nn.k2, rf[i], q[i], math.sqrt(nwi[i]))
            ci[i] = c
            li[i] = lk
        _update_lanes(Wi, sgi, ci, li, 0.0, ts, n2, ac, nwi)
    else:
        lw = eq15_gains(nn.S, nn.k1, 0.0)[1]  # the leakage does not depend on E
        for i in range(nb):
            cw[i] = eq15_gains(nn.S, nn.k1, ee[i])[0]
        _update_lanes(W, sg, cw, none, lw, ts, n1, ac, nw)
        if law == Law.TRACKING:
            _sq_dot_lanes(sgi, n2, ac, q)
            for i in range(nb):
                c, lk = eq16_gains_tracking(nn.gamma, q[i], nn.mu, rf[i], nn.k2, nn.T,
                                            nn.sigma)
                ci[i] = c
                li[i] = lk
            _update_lanes(Wi, sgi, ci, li, 0.0, ts, n2, ac, nwi)
        else:
            li2 = eq16_gains(nn.T, nn.k2, 0.0)[1]  # the leakage does not depend on E
            for i in range(nb):
                ci[i] = eq16_gains(nn.T, nn.k2, ee[i])[0]
            _update_lanes(Wi, sgi, ci, none, li2, ts, n2, ac, nwi)
    for i in range(nb):
        cf[i] = nn_fault(nw[i], nwi[i], u[i], dedt[i], nn.w_bound)
