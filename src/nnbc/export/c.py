"""Generate a self-contained C99 library of one loop's controller: ``nnbc_ctrl.h``,
``nnbc_ctrl.c`` and a README (``nnbc export-c``).

The C is written from the same equations, in the same operation order, as the compiled
Python stages in :mod:`nnbc.kernels` (``loop.closed_loop`` for the loop order,
``lead.lead_step``, ``classical.constant_bias_step`` / ``lead_integral_step``,
``baselines.adaptive_step``, ``nn.nn_step`` with ``nn._dot`` and ``fasttanh.tanh``,
``zone.zone_step`` with its stages ``lowpass_z1`` .. ``projection_z6``): every
generated line or block carries a comment naming the paper equation and the Python stage
it comes from.  The constants and the seeded initial weights are *not* derived here: they
are the compensator's :meth:`~nnbc.compensators.base.Compensator.pack` output for the
scenario's identified plant, lead and sample time, with the weights drawn from the first
generator of :func:`nnbc.sim.simulate.rngs` (the same draw as ``nnbc run`` with that
seed), written as exact hexadecimal floating-point literals.

With ``real="double"`` the generated step performs the IEEE-754 operations of the Python
kernel one for one, so a build without contraction (``-ffp-contract=off``, no fast-math)
reproduces the kernel bit for bit; ``real="float"`` rounds every constant to binary32 and
computes in float throughout (for an FPU without double precision, Cortex-M4F).
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, is_dataclass

import numpy as np

from nnbc.compensators.base import Context
from nnbc.errors import InputError
from nnbc.fileio import to_json
from nnbc.kernels import fasttanh as ft
from nnbc.kernels import nn as knn
from nnbc.kernels import zone as kz
from nnbc.kernels.codes import Kind, Law
from nnbc.sim.simulate import rngs

REALS = ("double", "float")

#: Fault codes of the generated library (the kernels' codes, nnbc.kernels.classical).
FAULTS = {"NONE": 0, "COMMAND": 1, "POSITION": 2, "WEIGHTS": 3, "STATE": 4}


_LAW_NAMES = {Law.PAPER: "LAW_PAPER", Law.SAT: "LAW_SAT",
              Law.SELMIC: "LAW_SELMIC", Law.TRACKING: "LAW_TRACKING"}


class ExportError(InputError):
    """A controller that cannot be exported: ``source`` is the option (``--compensator``,
    ``--seed``, ``--real``) and the message says why."""


@dataclass(frozen=True)
class Packed:
    """What the generator bakes in: the loop's constants and the compensator's packed
    parameter and initial state arrays (``Compensator.pack``)."""

    name: str
    kind: int
    p: np.ndarray
    s: np.ndarray
    lead: tuple          # (b0, b1, a1), nnbc.model.lead.Lead.discrete
    ts: float
    u_limits: tuple      # (lo, hi), +-inf where none
    null_bias: float     # identified zone centre: the degraded-mode bias
    seed: int
    options: dict


def pack_controller(scenario, compensator_name: str, seed: int = 0) -> Packed:
    """The constants of one loop of ``scenario`` with its compensator
    ``compensator_name``, as :class:`nnbc.sim.simulate.Loop` builds them for a run with
    ``seed`` (identified plant, lead, ``pack`` with the seed's first generator).

    Raises
    ------
    ExportError
        If the compensator is not in the scenario or cannot be exported.
    """
    if compensator_name not in scenario.compensators:
        raise ExportError(f"{compensator_name!r} is not a compensator of "
                          f"scenario {scenario.name!r} (there: "
                          f"{', '.join(scenario.compensators)})", source="--compensator")
    comp = scenario.compensators[compensator_name]
    if comp.not_exportable:
        raise ExportError(f"{compensator_name} cannot be exported: "
                          f"{comp.not_exportable}", source="--compensator")
    if comp.kind not in (Kind.CONSTANT_BIAS, Kind.LEAD_INTEGRAL, Kind.ADAPTIVE, Kind.NN,
                         Kind.ZONE):
        raise ExportError(f"{compensator_name}: no C generator for kind {comp.kind}",
                          source="--compensator")
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise ExportError(f"must be a non-negative integer, got {seed!r}", source="--seed")
    plant, lead = scenario.plant, scenario.lead
    rng_comp, _ = rngs(int(seed))
    p, s = comp.pack(Context(plant=plant, lead=lead, ts=plant.ts), rng_comp)
    (b0, b1), (_, a1) = lead.discrete(plant.ts)
    lo, hi = ((-math.inf, math.inf) if scenario.u_limits is None
              else (float(scenario.u_limits[0]), float(scenario.u_limits[1])))
    opts = asdict(comp) if is_dataclass(comp) else {}
    return Packed(name=compensator_name, kind=int(comp.kind),
                  p=np.ascontiguousarray(p, dtype=np.float64),
                  s=np.ascontiguousarray(s, dtype=np.float64),
                  lead=(float(b0), float(b1), float(a1)), ts=float(plant.ts),
                  u_limits=(lo, hi), null_bias=float(plant.null_bias), seed=int(seed),
                  options=opts)


# ---------------------------------------------------------------- literals
def _round(v: float, real: str) -> float:
    return float(np.float32(v)) if real == "float" else float(v)


def lit(v: float, real: str) -> str:
    """An exact C literal of ``v`` (rounded to binary32 for ``float``): hexadecimal
    floating point, so no decimal conversion is involved."""
    v = _round(v, real)
    if not math.isfinite(v):
        raise ExportError(f"constant {v!r} is not finite")
    s = v.hex() + ("f" if real == "float" else "")
    return f"({s})" if s.startswith("-") else s


def _dec(v: float, real: str) -> str:
    v = _round(v, real)
    return repr(float(np.float32(v))) if real == "float" else repr(v)


_DEC_LIT = re.compile(r"(?<![\w.])(\d+\.\d+)(?![\w.])")


def _floatify(code: str) -> str:
    """Suffix the decimal literals of hand-written code with ``f`` (float builds)."""
    return _DEC_LIT.sub(r"\1f", code)


class _Consts:
    """Named constants: ``#define`` lines with the exact literal and its decimal value."""

    def __init__(self, real: str):
        self.real = real
        self.lines: list[str] = []

    def add(self, name: str, v: float, what: str) -> str:
        self.lines.append(f"#define {name} {lit(v, self.real)} "
                          f"/* {_dec(v, self.real)}: {what} */")
        return name

    def array(self, name: str, values, what: str) -> str:
        vals = [lit(x, self.real) for x in np.asarray(values, dtype=np.float64)]
        body = ",\n".join("    " + ", ".join(vals[i:i + 3]) for i in range(0, len(vals), 3))
        self.lines.append(f"/* {what} */\nstatic const nnbc_real {name}[{len(vals)}] = {{\n"
                          f"{body}\n}};")
        return name


# ---------------------------------------------------------------- flops
def _tanh_flops(small: bool) -> int:
    # tanh_small: z = x*x (1), num (4), den (5), x + x*z*(num/den) (4)
    rational = 14
    # full: + y = 2|x| (1), k (2), r (4), Taylor 13 x (mul + add) (26), 2^-k (7),
    # (1 - t)/(1 + t) (3)
    return rational if small else rational + 1 + 2 + 4 + 26 + 7 + 3


def _dot_flops(n: int) -> int:
    return 2 * n + 3


def flops_per_step(pk: Packed) -> dict:
    """Floating-point operations (+ - * / sqrt; not comparisons, abs, negation, nor
    products of two constants, which the compiler folds) of one controller step, counted
    on the generated code stage by stage (no fault branch, no degraded mode).  ``tanh``
    calls of the libm (adaptive-inverse, ``tanh = "libm"``) count as one."""
    # e = ref - y (1); r = b0 e + z (2); z = b1 e - a1 r (3)
    stages = {"error + lead": 6}
    if pk.kind == Kind.CONSTANT_BIAS:
        stages["compensator"] = 1 + 1  # u = r + bias; diag u - r
    elif pk.kind == Kind.LEAD_INTEGRAL:
        gate = 4 if pk.p[3] > 0.0 else 0  # q = e/e0; g = 1/(1 + q q)
        # I = s + wi g (r + r_prev) (4); u = r + bias + I (2); diag u - r (1)
        stages["compensator"] = gate + 4 + 2 + 1
    elif pk.kind == Kind.ADAPTIVE:
        # rho = tanh(r/delta) (2); phi_r (2); phi_l (1); u (4); ee, rr (2);
        # en (6); a_hat, b_hat updates (3 + 3); diag u - r (1)
        stages["compensator"] = 2 + 2 + 1 + 4 + 2 + 6 + 3 + 3 + 1
    elif pk.kind == Kind.ZONE:
        # Z1 r_f (3); Z2 tanh((r_f + h rho)/delta) (3 + libm tanh 1); Z3 sr, sl (4),
        # w (3); Z4 u (1); Z1 r_l (3); Z5a q, g (4), g rp, r_l - rp, g (..) (3);
        # b_hat, a_hat updates (2 x 3); Z5b shrink (1, taken on a flip only: counted);
        # k_flip + 1 (1); Z6 hi - wmin, lo + wmin (2), width test (1), midpoint branch
        # (2 + 2 + 2, taken only when the width is below wmin: not counted); diag u - r (1)
        stages["direction neuron (Z1, Z2)"] = 3 + 3 + 1
        stages["output layer, command (Z3, Z4)"] = 4 + 3 + 1
        stages["learning (Z1, Z5a, Z5b)"] = 3 + 4 + 3 + 6 + 1 + 1
        stages["projection (Z6) + diag"] = 2 + 1 + 1
    else:
        p = pk.p
        n1, n2 = int(p[knn.NP.n1]), int(p[knn.NP.n2])
        law = int(p[knn.NP.law])
        fast = p[knn.NP.tanh] == 0.0
        small = p[knn.NP.small] != 0.0
        th = _tanh_flops(small) if fast else 1
        stages["de/dt"] = 2 + 3
        stages["NN2 input (12)"] = (1 if p[knn.NP.self_ref] != 0.0 else 0) + 2 + 2
        stages["NN2 forward (11)"] = n2 * (4 + th) + _dot_flops(n2)
        stages["command (14)"] = 2
        # x (1 if deviation); scale, x_n (2); layer; dot; tau_hat (1 unless paper)
        stages["NN1 forward (9)"] = ((1 if p[knn.NP.nn1_command] == 0.0 else 0) + 2 + n1 * (2 + th)
                                     + _dot_flops(n1) + (0 if law == Law.PAPER else 1))
        if law == Law.SELMIC:
            stages["learning signal"] = 2  # rf = de/dt + Lambda e
            # slope (5 n1 + 1); |Wi| (dot + sqrt); cw (3); lw (2); W (8 n1); ci (2);
            # li (6); Wi (5 n2)
            stages["tuning laws"] = (n1 * 5 + 1) + (_dot_flops(n2) + 1) + 3 + 2 + n1 * 8 \
                + 2 + 6 + n2 * 5
        else:
            # E = r - tau_hat (1); LAW_TRACKING: ee (1), rf (5)
            stages["learning signal"] = 1 + (6 if law == Law.TRACKING else 0)
            upd = 2 + n1 * 5  # cw, lw; W
            upd += (_dot_flops(n2) + 3 + 3) if law == Law.TRACKING else 2  # ci, li
            stages["tuning laws (15)-(16)"] = upd + n2 * 5  # Wi
        stages["norms + diag"] = _dot_flops(n1) + _dot_flops(n2) + 1
    stages["total"] = sum(stages.values())
    return stages


# ---------------------------------------------------------------- generation
_FAULT_DEFS = "\n".join(f"#define NNBC_FAULT_{k} {v}" for k, v in FAULTS.items())

_TANH_C = r"""
/* nnbc.kernels.fasttanh.tanh_small: Cephes' rational approximation
   x + x z P(z)/Q(z), z = x^2 (|x| < 0.625) */
static nnbc_real nnbc_tanh_small(nnbc_real x)
{
    nnbc_real z = x * x;
    nnbc_real num = (NNBC_TANH_P0 * z + NNBC_TANH_P1) * z + NNBC_TANH_P2;
    nnbc_real den = ((z + NNBC_TANH_Q0) * z + NNBC_TANH_Q1) * z + NNBC_TANH_Q2;
    return x + x * z * (num / den);
}
"""

_TANH_FULL_C = r"""
/* nnbc.kernels.fasttanh.tanh: branch selection of the kernel (selects only):
   |x| < 0.625 rational, else (1 - t)/(1 + t), t = exp(-2|x|) by Cody-Waite reduction
   t = 2^-k exp(-r), a degree-13 Taylor polynomial and the binary digits of k */
static nnbc_real nnbc_tanh(nnbc_real x)
{
    nnbc_real ax = NNBC_FABS(x);
    nnbc_real z = x * x;
    nnbc_real num = (NNBC_TANH_P0 * z + NNBC_TANH_P1) * z + NNBC_TANH_P2;
    nnbc_real den = ((z + NNBC_TANH_Q0) * z + NNBC_TANH_Q1) * z + NNBC_TANH_Q2;
    nnbc_real small = x + x * z * (num / den);
    nnbc_real y = 2.0 * ax;
    nnbc_real fk, r, q, poly, t, large, out;
    int k;
    if (!(y < NNBC_TANH_YMAX)) { /* also NaN: keeps k in [0, 64] */
        y = NNBC_TANH_YMAX;
    }
    k = (int)(y * NNBC_TANH_INV_LN2 + 0.5);
    fk = (nnbc_real)k;
    r = (y - fk * NNBC_TANH_LN2_HI) - fk * NNBC_TANH_LN2_LO; /* exp(-y) = 2^-k exp(-r) */
    q = -r;
    poly = NNBC_TANH_F13;
    poly = poly * q + NNBC_TANH_F12;
    poly = poly * q + NNBC_TANH_F11;
    poly = poly * q + NNBC_TANH_F10;
    poly = poly * q + NNBC_TANH_F9;
    poly = poly * q + NNBC_TANH_F8;
    poly = poly * q + NNBC_TANH_F7;
    poly = poly * q + NNBC_TANH_F6;
    poly = poly * q + NNBC_TANH_F5;
    poly = poly * q + NNBC_TANH_F4;
    poly = poly * q + NNBC_TANH_F3;
    poly = poly * q + NNBC_TANH_F2;
    poly = poly * q + NNBC_TANH_F1;
    poly = poly * q + NNBC_TANH_F0;
    t = poly; /* 2^-k by the binary digits of k: exact multiplications */
    t = t * ((k & 1) ? 0.5 : 1.0);
    t = t * ((k & 2) ? 0.25 : 1.0);
    t = t * ((k & 4) ? 0.0625 : 1.0);
    t = t * ((k & 8) ? 0.00390625 : 1.0);
    t = t * ((k & 16) ? NNBC_TANH_2M16 : 1.0);
    t = t * ((k & 32) ? NNBC_TANH_2M32 : 1.0);
    t = t * ((k & 64) ? NNBC_TANH_2M64 : 1.0);
    large = (1.0 - t) / (1.0 + t);
    large = (x < 0.0) ? -large : large; /* copysign(large, x); x = +-0 handled below */
    out = (ax < 0.625) ? small : large;
    if (x != x || x == 0.0) { /* NaN; and +-0 keeps its sign */
        out = x;
    }
    return out;
}
"""

_DOT_C = r"""
/* nnbc.kernels.nn._dot: sum_j x[j] y[j] with four interleaved partial sums, combined
   as (a0 + a1) + (a2 + a3) (the kernel's fixed order of operations) */
static nnbc_real nnbc_dot(const nnbc_real *x, const nnbc_real *y, int n)
{
    nnbc_real a0 = 0.0, a1 = 0.0, a2 = 0.0, a3 = 0.0;
    int m = n - n % 4;
    int j;
    for (j = 0; j < m; j += 4) {
        a0 += x[j] * y[j];
        a1 += x[j + 1] * y[j + 1];
        a2 += x[j + 2] * y[j + 2];
        a3 += x[j + 3] * y[j + 3];
    }
    for (j = m; j < n; ++j) {
        a0 += x[j] * y[j];
    }
    return (a0 + a1) + (a2 + a3);
}
"""


def _tanh_consts(c: _Consts):
    c.add("NNBC_TANH_P0", ft._P0, "Cephes tanh P0")
    c.add("NNBC_TANH_P1", ft._P1, "Cephes tanh P1")
    c.add("NNBC_TANH_P2", ft._P2, "Cephes tanh P2")
    c.add("NNBC_TANH_Q0", ft._Q0, "Cephes tanh Q0")
    c.add("NNBC_TANH_Q1", ft._Q1, "Cephes tanh Q1")
    c.add("NNBC_TANH_Q2", ft._Q2, "Cephes tanh Q2")


def _tanh_full_consts(c: _Consts):
    c.add("NNBC_TANH_LN2_HI", ft._LN2_HI, "ln 2, high part (fdlibm)")
    c.add("NNBC_TANH_LN2_LO", ft._LN2_LO, "ln 2, low part (fdlibm)")
    c.add("NNBC_TANH_INV_LN2", ft._INV_LN2, "1/ln 2")
    c.add("NNBC_TANH_YMAX", ft._YMAX, "2|x| beyond which tanh rounds to +-1")
    for k, f in enumerate(ft._F):
        c.add(f"NNBC_TANH_F{k}", f, f"1/{k}!")
    c.add("NNBC_TANH_2M16", 2.0 ** -16, "2^-16")
    c.add("NNBC_TANH_2M32", 2.0 ** -32, "2^-32")
    c.add("NNBC_TANH_2M64", 2.0 ** -64, "2^-64")


def _gen_constant_bias(pk: Packed, c: _Consts):
    c.add("NNBC_BIAS", pk.p[0], "constant null-bias command (Fig. 3), pack() p[0]")
    fields = []
    init = []
    body = """    /* Fig. 3, u = r + bias: nnbc.kernels.classical.constant_bias_step */
    u = r + NNBC_BIAS;
    s->diag[0] = u - r;
    s->diag[1] = 0.0;
    (void)e;
    *fault = NNBC_FAULT_NONE;
    return u;"""
    est = [("null_bias", "the null-bias command (constant)", "NNBC_BIAS")]
    return fields, init, "    nnbc_real u;\n", body, est, ("compensation", "zero")


def _gen_lead_integral(pk: Packed, c: _Consts):
    p = pk.p
    c.add("NNBC_BIAS", p[0], "constant part of the command, pack() p[0]")
    c.add("NNBC_WI_TS_2", p[1], "wi Ts / 2 (Tustin integral gain), pack() p[1]")
    c.add("NNBC_I_LIMIT", p[2], "anti-windup clamp of |I|, pack() p[2]")
    gated = p[3] > 0.0
    if gated:
        c.add("NNBC_E0", p[3], "error gate scale e0, pack() p[3]")
    fields = ["    nnbc_real integ; /* I, s[0] */",
              "    nnbc_real r_prev; /* previous lead output, s[1] */"]
    init = [f"    s->integ = {lit(pk.s[0], c.real)};", f"    s->r_prev = {lit(pk.s[1], c.real)};"]
    gate = ("""    /* error gate g = 1 / (1 + (e/e0)^2): lead_integral_step (p[3] > 0) */
    q = e / NNBC_E0;
    g = 1.0 / (1.0 + q * q);
""" if gated else "    g = 1.0; /* no gate: p[3] = 0 */\n    (void)e;\n")
    body = f"""    /* u = r + bias + I, I the Tustin integral of g wi r:
       nnbc.kernels.classical.lead_integral_step */
{gate}    integ = s->integ + NNBC_WI_TS_2 * g * (r + s->r_prev);
    integ = (integ > -NNBC_I_LIMIT) ? integ : -NNBC_I_LIMIT; /* max(integ, -p[2]) */
    integ = (integ < NNBC_I_LIMIT) ? integ : NNBC_I_LIMIT;   /* min(integ, p[2]) */
    s->integ = integ;
    s->r_prev = r;
    u = r + NNBC_BIAS + integ;
    s->diag[0] = u - r;
    s->diag[1] = integ;
    *fault = NNBC_FAULT_NONE;
    return u;"""
    decl = "    nnbc_real u, g, integ;\n" + ("    nnbc_real q;\n" if gated else "")
    est = [("null_bias", "the learned null-bias command bias + I",
            "NNBC_BIAS + s->integ"),
           ("integral", "the integral I", "s->integ")]
    return fields, init, decl, body, est, ("compensation", "integral")


def _gen_adaptive(pk: Packed, c: _Consts):
    p = pk.p
    c.add("NNBC_GAMMA_TS", p[0], "adaptation gain gamma Ts, pack() p[0]")
    c.add("NNBC_DELTA", p[1], "smooth-switch width delta, pack() p[1]")
    c.add("NNBC_EDGE_MIN", p[2], "projection lower bound a0 - span, pack() p[2]")
    c.add("NNBC_EDGE_MAX", p[3], "projection upper bound b0 + span, pack() p[3]")
    c.add("NNBC_E0", p[4], "error normalisation e0, pack() p[4]")
    c.add("NNBC_H", p[5], "identified half width (gate), pack() p[5]")
    fields = ["    nnbc_real a_hat; /* left edge estimate, s[0] */",
              "    nnbc_real b_hat; /* right edge estimate, s[1] */"]
    init = [f"    s->a_hat = {lit(pk.s[0], c.real)};", f"    s->b_hat = {lit(pk.s[1], c.real)};"]
    body = """    /* smooth switch phi_r = (1 + tanh(r/delta))/2 (Zhou, Wen & Zhang 2006):
       nnbc.kernels.baselines.adaptive_step */
    rho = NNBC_TANH_LIBM(r / NNBC_DELTA);
    phr = 0.5 * (1.0 + rho);
    phl = 1.0 - phr;
    ah = s->a_hat;
    bh = s->b_hat;
    /* dead-zone inverse u = r + phi_r b_hat + phi_l a_hat (Tao & Kokotovic 1994) */
    u = r + phr * bh + phl * ah;
    /* normalised, gated error en = e / (1 + (e/e0)^2) / (1 + (r/h)^2) */
    ee = e / NNBC_E0;
    rr = r / NNBC_H;
    en = e / (1.0 + ee * ee) / (1.0 + rr * rr);
    /* forward-Euler adaptation with projection onto [a0 - span, b0 + span] */
    ah = ah + NNBC_GAMMA_TS * phl * en;
    ah = (ah > NNBC_EDGE_MIN) ? ah : NNBC_EDGE_MIN;
    ah = (ah < NNBC_EDGE_MAX) ? ah : NNBC_EDGE_MAX;
    bh = bh + NNBC_GAMMA_TS * phr * en;
    bh = (bh > NNBC_EDGE_MIN) ? bh : NNBC_EDGE_MIN;
    bh = (bh < NNBC_EDGE_MAX) ? bh : NNBC_EDGE_MAX;
    if (ah > bh) { /* a_hat <= b_hat */
        nnbc_real m = 0.5 * (ah + bh);
        ah = m;
        bh = m;
    }
    s->a_hat = ah;
    s->b_hat = bh;
    s->diag[0] = u - r;
    s->diag[1] = bh;
    *fault = (isfinite(ah) && isfinite(bh)) ? NNBC_FAULT_NONE : NNBC_FAULT_STATE;
    return u;"""
    decl = "    nnbc_real u, rho, phr, phl, ah, bh, ee, rr, en;\n"
    est = [("edge_lo", "the left dead-zone edge estimate a_hat", "s->a_hat"),
           ("edge_hi", "the right dead-zone edge estimate b_hat", "s->b_hat"),
           ("null_bias", "the null-bias estimate (a_hat + b_hat)/2",
            "0.5 * (s->a_hat + s->b_hat)")]
    return fields, init, decl, body, est, ("compensation", "b_hat")


#: nn-zone's warm start: the header declaration and the definition (the test of
#: nnbc.compensators.zone.init_admissible, the same comparisons in the same order).
_WARM_H = """/* nnbc_ctrl_init, then start from the edge estimates edge_lo < edge_hi (e.g. read
   with nnbc_ctrl_edge_lo/_hi and saved before power-down): nn-zone's options a_init,
   b_init. Returns 0, or -1 and leaves the plain init if they are not finite or not
   inside the projection set Z6 (lo <= edge_lo, edge_hi <= hi, width >= wmin). */
int nnbc_ctrl_init_estimates(nnbc_ctrl_state *s, nnbc_real edge_lo, nnbc_real edge_hi);

"""
_WARM_C = """
int nnbc_ctrl_init_estimates(nnbc_ctrl_state *s, nnbc_real edge_lo, nnbc_real edge_hi)
{
    nnbc_ctrl_init(s);
    /* nnbc.compensators.zone.init_admissible: finite, inside Z6's set, ordered */
    if (!(isfinite(edge_lo) && isfinite(edge_hi) && NNBC_LO <= edge_lo
          && edge_hi <= NNBC_HI && edge_hi - edge_lo >= NNBC_WMIN && edge_lo < edge_hi)) {
        return -1;
    }
    s->a_hat = edge_lo;
    s->b_hat = edge_hi;
    return 0;
}
"""


def _gen_zone(pk: Packed, c: _Consts):
    p, s0 = pk.p, pk.s
    R = c.real
    c.add("NNBC_GAMMA_TS", p[kz.ZP.gamma_ts], "learning rate gamma Ts (Z5a), p[ZP_GAMMA_TS]")
    c.add("NNBC_H", p[kz.ZP.h], "hysteresis h of the direction neuron (Z2), p[ZP_H]")
    c.add("NNBC_DELTA", p[kz.ZP.delta], "tanh scale delta of the direction neuron (Z2), "
          "p[ZP_DELTA]")
    c.add("NNBC_ALPHA_R", p[kz.ZP.alpha_r], "switch-input low-pass coefficient (Z1), "
          "p[ZP_ALPHA_R]")
    c.add("NNBC_ALPHA_L", p[kz.ZP.alpha_l], "learning-signal low-pass coefficient (Z1), "
          "p[ZP_ALPHA_L]")
    c.add("NNBC_R0", p[kz.ZP.r0], "near-rest gate scale r0 (Z5a, Z5b), p[ZP_R0]")
    c.add("NNBC_LO", p[kz.ZP.lo], "projection lower bound a0 - span (Z6), p[ZP_LO]")
    c.add("NNBC_HI", p[kz.ZP.hi], "projection upper bound b0 + span (Z6), p[ZP_HI]")
    c.add("NNBC_WMIN", p[kz.ZP.wmin], "smallest zone width wmin (Z6), p[ZP_WMIN]")
    c.add("NNBC_NDWELL", p[kz.ZP.n_dwell], "dwell time in samples (Z5a, Z5b), p[ZP_NDWELL]")
    c.add("NNBC_SHRINK", p[kz.ZP.shrink], "chatter shrink step (Z5b), p[ZP_SHRINK]")
    fields = ["    nnbc_real a_hat;  /* lower edge estimate (weight of sigma_L), s[ZS_A] */",
              "    nnbc_real b_hat;  /* upper edge estimate (weight of sigma_R), s[ZS_B] */",
              "    nnbc_real rho;    /* direction neuron, s[ZS_RHO] */",
              "    nnbc_real r_f;    /* low-passed lead output, switch input, s[ZS_RF] */",
              "    nnbc_real r_l;    /* low-passed lead output, learning signal, s[ZS_RL] */",
              "    nnbc_real k_flip; /* samples since the last flip (<= NNBC_NDWELL), "
              "s[ZS_KFLIP] */"]
    init = [f"    s->a_hat = {lit(s0[kz.ZS.a_hat], R)};",
            f"    s->b_hat = {lit(s0[kz.ZS.b_hat], R)};",
            f"    s->rho = {lit(s0[kz.ZS.rho], R)};",
            f"    s->r_f = {lit(s0[kz.ZS.r_f], R)};",
            f"    s->r_l = {lit(s0[kz.ZS.r_l], R)};",
            f"    s->k_flip = {lit(s0[kz.ZS.k_flip], R)};"]
    # min(x, y) / max(x, y) of the kernels (numba, Python's algorithm): min = y if y < x
    # else x, max = y if y > x else x
    body = """    /* nnbc.kernels.zone.zone_step (docs/zone.md); the true edges are not read */
    (void)e;
    /* eq. (Z1), switch input r_f += alpha_r (r - r_f): zone.lowpass_z1 */
    r_f = s->r_f + NNBC_ALPHA_R * (r - s->r_f);
    s->r_f = r_f;
    /* eq. (Z2), recurrent direction neuron rho = tanh((r_f + h rho_prev)/delta):
       zone.direction_neuron_z2 (math.tanh: the C library's tanh) */
    rho_prev = s->rho;
    rho = NNBC_TANH_LIBM((r_f + NNBC_H * rho_prev) / NNBC_DELTA);
    s->rho = rho;
    a_hat = s->a_hat;
    b_hat = s->b_hat;
    /* eq. (Z3), output units sigma_R = (1 + rho)/2, sigma_L = (1 - rho)/2,
       w = sigma_R b_hat + sigma_L a_hat: zone.output_layer_z3 */
    sr = 0.5 * (1.0 + rho);
    sl = 0.5 * (1.0 - rho);
    w = sr * b_hat + sl * a_hat;
    /* eq. (Z4), command u = r + w: zone.command_z4 */
    u = r + w;
    /* eq. (Z1), learning signal r_l += alpha_l (r - r_l): zone.lowpass_z1 */
    r_l = s->r_l + NNBC_ALPHA_L * (r - s->r_l);
    s->r_l = r_l;
    k_flip = s->k_flip;
    /* eq. (Z5a), rest law, only after the dwell time (k_flip >= n_dwell):
       eps_R = g max(r_l, 0), eps_L = g min(r_l, 0), g = 1/(1 + (r_l/r0)^2):
       zone.rest_law_z5 */
    if (!(k_flip >= NNBC_NDWELL)) {
        er = 0.0;
        el = 0.0;
    } else {
        nnbc_real q = r_l / NNBC_R0;
        nnbc_real g = 1.0 / (1.0 + q * q);
        nnbc_real rp = (r_l > 0.0) ? r_l : 0.0;
        er = g * rp;
        el = g * (r_l - rp);
    }
    /* forward-Euler updates, each weight times its own unit: zone.zone_step */
    b_hat = b_hat + NNBC_GAMMA_TS * sr * er;
    a_hat = a_hat + NNBC_GAMMA_TS * sl * el;
    /* eq. (Z5b), chatter law: a flip of rho near rest (|r_f| < r0) within the dwell
       time moves the edge of the side being left inwards: zone.chatter_law_z5b */
    flipped = ((rho_prev > 0.0) != (rho > 0.0)) && rho_prev != 0.0;
    if (flipped && NNBC_FABS(r_f) < NNBC_R0 && k_flip < NNBC_NDWELL) {
        if (rho_prev > 0.0) {
            b_hat = b_hat - NNBC_SHRINK;
        } else {
            a_hat = a_hat + NNBC_SHRINK;
        }
    }
    /* k_flip = 0 on a flip, else min(k_flip + 1, n_dwell): zone.zone_step */
    if (flipped) {
        s->k_flip = 0.0;
    } else {
        nnbc_real kf = k_flip + 1.0;
        s->k_flip = (NNBC_NDWELL < kf) ? NNBC_NDWELL : kf;
    }
    /* eq. (Z6), projection onto lo <= a_hat, b_hat <= hi, b_hat - a_hat >= wmin
       (min/max as the kernel's: max(x, y) = y > x ? y : x): zone.projection_z6 */
    a_hat = (NNBC_LO > a_hat) ? NNBC_LO : a_hat;
    lim = NNBC_HI - NNBC_WMIN;
    a_hat = (lim < a_hat) ? lim : a_hat;
    lim = NNBC_LO + NNBC_WMIN;
    b_hat = (lim > b_hat) ? lim : b_hat;
    b_hat = (NNBC_HI < b_hat) ? NNBC_HI : b_hat;
    if (b_hat - a_hat < NNBC_WMIN) {
        nnbc_real m = 0.5 * (a_hat + b_hat);
        lim = NNBC_LO + 0.5 * NNBC_WMIN;
        m = (lim > m) ? lim : m;
        lim = NNBC_HI - 0.5 * NNBC_WMIN;
        m = (lim < m) ? lim : m;
        a_hat = m - 0.5 * NNBC_WMIN;
        b_hat = m + 0.5 * NNBC_WMIN;
    }
    s->a_hat = a_hat;
    s->b_hat = b_hat;
    s->diag[0] = u - r;
    s->diag[1] = rho;
    /* the finite-state check of zone.zone_step */
    if (!(isfinite(u) && isfinite(a_hat) && isfinite(b_hat) && isfinite(r_l)
          && isfinite(r_f))) {
        *fault = NNBC_FAULT_STATE;
        return u;
    }
    *fault = NNBC_FAULT_NONE;
    return u;"""
    decl = ("    nnbc_real r_f, rho_prev, rho, a_hat, b_hat, sr, sl, w, u, r_l, k_flip;\n"
            "    nnbc_real er, el, lim;\n"
            "    int flipped;\n")
    est = [("edge_lo", "the lower dead-zone edge estimate a_hat (output weight of sigma_L)",
            "s->a_hat"),
           ("edge_hi", "the upper dead-zone edge estimate b_hat (output weight of sigma_R)",
            "s->b_hat"),
           ("null_bias", "the null-bias estimate (a_hat + b_hat)/2",
            "0.5 * (s->a_hat + s->b_hat)")]
    return fields, init, decl, body, est, ("compensation", "direction")


def _gen_nn(pk: Packed, c: _Consts):
    p, s0 = pk.p, pk.s
    law = int(p[knn.NP.law])
    n1, n2 = int(p[knn.NP.n1]), int(p[knn.NP.n2])
    lay = knn.layout(n1, n2)
    fast = p[knn.NP.tanh] == 0.0
    small = p[knn.NP.small] != 0.0
    c.add("NNBC_TS", p[knn.NP.ts], "sample time Ts [s], p[NP.ts]")
    c.add("NNBC_DALPHA", p[knn.NP.de_alpha], "de/dt low-pass coefficient, p[NP.de_alpha]")
    c.add("NNBC_EPS_W", p[knn.NP.eps_w], "NN2 input normalisation eps_w, p[NP.eps_w]")
    c.add("NNBC_EPS_DE", p[knn.NP.eps_de], "NN2 input normalisation eps_de, p[NP.eps_de]")
    c.add("NNBC_BIAS", p[knn.NP.bias], "constant bias kept in the command, p[NP.bias]")
    c.add("NNBC_EPS1", p[knn.NP.eps1], "NN1 input normalisation eps1, p[NP.eps1]")
    c.add("NNBC_S", p[knn.NP.S], "NN1 learning gain S, p[NP.S]")
    c.add("NNBC_T", p[knn.NP.T], "NN2 learning gain T, p[NP.T]")
    c.add("NNBC_K1", p[knn.NP.k1], "leakage k1, p[NP.k1]")
    c.add("NNBC_K2", p[knn.NP.k2], "leakage k2, p[NP.k2]")
    c.add("NNBC_WMAX", p[knn.NP.w_bound], "weight-norm bound, p[NP.w_bound]")
    if law == Law.TRACKING:
        c.add("NNBC_GAMMA", p[knn.NP.gamma], "NN2 learning rate gamma, p[NP.gamma]")
        c.add("NNBC_E0", p[knn.NP.e0], "error normalisation e0, p[NP.e0]")
        c.add("NNBC_DEW", p[knn.NP.de_weight],
              "de/dt weight of the learning signal, p[NP.de_weight]")
        c.add("NNBC_MU", p[knn.NP.mu], "normalisation mu, p[NP.mu]")
        c.add("NNBC_SIGMA", p[knn.NP.sigma], "constant leakage sigma [1/s], p[NP.sigma]")
    elif law == Law.SELMIC:
        c.add("NNBC_LAM", p[knn.NP.lam], "Lambda of the filtered tracking error, p[NP.lam]")
    c.array("NNBC_V", p[lay["V"]:lay["v0"]], "NN1 input weights V (seeded draw), p[V]")
    c.array("NNBC_V0", p[lay["v0"]:lay["Vi0"]], "NN1 biases v0 (seeded draw), p[v0]")
    c.array("NNBC_VI0", p[lay["Vi0"]:lay["Vi1"]],
            "NN2 input weights Vi, row 0 (times the first input), p[Vi0]")
    c.array("NNBC_VI1", p[lay["Vi1"]:lay["v0i"]],
            "NN2 input weights Vi, row 1 (times de/dt), p[Vi1]")
    c.array("NNBC_V0I", p[lay["v0i"]:lay["p_size"]], "NN2 biases v0i (seeded draw), p[v0i]")
    c.array("NNBC_W_INIT", s0[lay["W"]:lay["Wi"]], "initial NN1 output weights W, s[W]")
    c.array("NNBC_WI_INIT", s0[lay["Wi"]:lay["tail"]], "initial NN2 output weights Wi, s[Wi]")
    t0 = lay["tail"]
    fields = ["    nnbc_real W[NNBC_N1];   /* NN1 output weights, s[0:n1] */",
              "    nnbc_real Wi[NNBC_N2];  /* NN2 output weights, s[n1:n1+n2] */",
              "    nnbc_real wnn_prev;     /* previous w_NN, s[S_WNN] */",
              "    nnbc_real e_prev;       /* previous error, s[S_EPREV] */",
              "    nnbc_real dedt;         /* filtered de/dt, s[S_DEDT] */",
              "    nnbc_real rmax;         /* running max |x| (NN1 normalisation), s[S_RMAX] */",
              "    int started;            /* first sample done, s[S_STARTED] */",
              "    nnbc_real sig[NNBC_N1]; /* NN1 hidden outputs sigma (work) */",
              "    nnbc_real sig_i[NNBC_N2]; /* NN2 hidden outputs sigma_i (work) */"]
    R = c.real
    init = ["    for (j = 0; j < NNBC_N1; ++j) {",
            "        s->W[j] = NNBC_W_INIT[j];",
            f"        s->sig[j] = {lit(0.0, R)};",
            "    }",
            "    for (j = 0; j < NNBC_N2; ++j) {",
            "        s->Wi[j] = NNBC_WI_INIT[j];",
            f"        s->sig_i[j] = {lit(0.0, R)};",
            "    }",
            f"    s->wnn_prev = {lit(s0[t0 + knn.S_WNN], R)};",
            f"    s->e_prev = {lit(s0[t0 + knn.S_EPREV], R)};",
            f"    s->dedt = {lit(s0[t0 + knn.S_DEDT], R)};",
            f"    s->rmax = {lit(s0[t0 + knn.S_RMAX], R)};",
            f"    s->started = {int(s0[t0 + knn.S_STARTED] != 0.0)};"]
    if fast and small:
        th, thwhat = "nnbc_tanh_small", ("nnbc.kernels.fasttanh.layer{n}_small (every "
                                         "pre-activation below fasttanh.SMALL: p[NP.small])")
    elif fast:
        th, thwhat = "nnbc_tanh", "nnbc.kernels.fasttanh.layer{n}"
    else:
        th, thwhat = "NNBC_TANH_LIBM", "the C library's tanh (p[NP.tanh] = libm)"
    x1 = ("r + s->wnn_prev; /* self_ref: r + w_NN of the previous sample */"
          if p[knn.NP.self_ref] != 0.0 else "r; /* self_ref = false */")
    xin = ("r + wnn; /* nn1_input = deviation */" if p[knn.NP.nn1_command] == 0.0
           else "u; /* nn1_input = command */")
    tau = ("nn1; /* LAW_PAPER: tau_hat = W^T sigma */" if law == Law.PAPER
           else "x - nn1; /* NN1 models the saturation part: tau_hat = x - W^T sigma */")
    if law == Law.TRACKING:
        rf = """    /* learning signal eps = (de_weight de/dt + e)/(1 + (e/e0)^2), LAW_TRACKING */
    ee = e / NNBC_E0;
    rf = (NNBC_DEW * dedt + e) / (1.0 + ee * ee);"""
    elif law == Law.SELMIC:
        rf = """    /* filtered tracking error rf = de/dt + Lambda e */
    rf = dedt + NNBC_LAM * e;"""
    else:
        rf = ("    /* the kernel's filtered tracking error rf is unused by the laws "
              "(15)-(16) as printed */\n    (void)e;")
    if law == Law.SELMIC:
        laws = """    /* 6. tuning laws of Selmic & Lewis (2000), forward Euler (LAW_SELMIC):
       nnbc.kernels.nn.nn_step step 6 */
    slope = 0.0; /* NN1's slope d tau_hat/dx, weights before the update */
    for (j = 0; j < NNBC_N1; ++j) {
        nnbc_real sg = s->sig[j];
        slope += s->W[j] * (1.0 - sg * sg) * NNBC_V[j];
    }
    slope /= scale;
    wi_norm = NNBC_SQRT(nnbc_dot(s->Wi, s->Wi, NNBC_N2));
    cw = -NNBC_S * wnn * rf / scale;
    lw = NNBC_K1 * NNBC_S * arf;
    for (j = 0; j < NNBC_N1; ++j) {
        nnbc_real sg = s->sig[j];
        s->W[j] = s->W[j] + NNBC_TS * (cw * ((1.0 - sg * sg) * NNBC_V[j]) - lw * s->W[j]);
    }
    ci = NNBC_T * rf * slope;
    li = NNBC_K1 * NNBC_T * arf + NNBC_K2 * NNBC_T * arf * wi_norm;"""
        decl_extra = ", slope, wi_norm"
    else:
        laws = """    /* 6. tuning law of W, eq. (15), forward Euler: nnbc.kernels.nn.nn_step
       step 6 */
    cw = -NNBC_S * E;
    lw = NNBC_K1 * NNBC_S;
    for (j = 0; j < NNBC_N1; ++j) {
        s->W[j] = s->W[j] + NNBC_TS * (cw * s->sig[j] - lw * s->W[j]);
    }
"""
        if law == Law.TRACKING:
            laws += """    /* tuning law of Wi: normalised gradient on the tracking error, leakage
       k2 T |eps| + sigma (LAW_TRACKING), forward Euler */
    ci = NNBC_GAMMA / (nnbc_dot(s->sig_i, s->sig_i, NNBC_N2) + NNBC_MU) * rf;
    li = NNBC_K2 * NNBC_T * arf + NNBC_SIGMA;"""
        else:
            laws += """    /* tuning law of Wi, eq. (16), forward Euler */
    ci = NNBC_T * E;
    li = NNBC_K2 * NNBC_T;"""
        decl_extra = ""
    # E = r - tau_hat (unnumbered, after eq. 16) drives the laws (15)-(16) as printed;
    # |rf| the leakage of the Selmic-type and tracking laws (the kernel computes both
    # always; unused ones are not emitted: they change no result)
    e_line = ("    E = r - tau_hat; /* E of Section III.B (unnumbered), the learning "
              "signal of (15)-(16) */\n" if law != Law.SELMIC else "")
    arf_line = ("    arf = NNBC_FABS(rf);\n"
                if law in (Law.SELMIC, Law.TRACKING) else "")
    body = f"""    /* 1. de/dt: backward difference, low-passed (backward Euler):
       nnbc.kernels.nn.nn_step step 1 */
    if (s->started == 0) {{
        raw = 0.0;
        s->started = 1;
    }} else {{
        raw = (e - s->e_prev) / NNBC_TS;
    }}
    s->e_prev = e;
    dedt = s->dedt + NNBC_DALPHA * (raw - s->dedt);
    s->dedt = dedt;
    /* 2. NN2 input, eq. (12), normalised w/(|w| + eps): nnbc.kernels.nn.nn_step step 2 */
    x1 = {x1}
    x1n = x1 / (NNBC_FABS(x1) + NNBC_EPS_W);
    x2n = dedt / (NNBC_FABS(dedt) + NNBC_EPS_DE);
    /* 3. NN2 forward, eq. (11): sigma_i = tanh(Vi^T w + v0i), w_NN = Wi^T sigma_i;
       nnbc.kernels.nn.nn_step step 3, {thwhat.format(n=2)} */
    for (j = 0; j < NNBC_N2; ++j) {{
        s->sig_i[j] = {th}(NNBC_VI0[j] * x1n + NNBC_VI1[j] * x2n + NNBC_V0I[j]);
    }}
    wnn = nnbc_dot(s->Wi, s->sig_i, NNBC_N2);
    s->wnn_prev = wnn;
    /* 4. command, eq. (14): u = r + c + w_NN; nnbc.kernels.nn.nn_step step 4 */
    u = r + NNBC_BIAS + wnn;
    /* 5. NN1 forward, eq. (9): input normalised by its running maximum,
       sigma = tanh(V x_n + v0), tau_hat; nnbc.kernels.nn.nn_step step 5,
       {thwhat.format(n=1)} */
    x = {xin}
    ax = NNBC_FABS(x);
    rmax = (s->rmax > ax) ? s->rmax : ax; /* max(s[S_RMAX], |x|) */
    s->rmax = rmax;
    scale = rmax + NNBC_EPS1;
    xn = x / scale;
    for (j = 0; j < NNBC_N1; ++j) {{
        s->sig[j] = {th}(NNBC_V[j] * xn + NNBC_V0[j]);
    }}
    nn1 = nnbc_dot(s->W, s->sig, NNBC_N1);
    tau_hat = {tau}
{e_line}{rf}
{arf_line}{laws}
    for (j = 0; j < NNBC_N2; ++j) {{
        nnbc_real wij = s->Wi[j];
        s->Wi[j] = wij + NNBC_TS * (ci * s->sig_i[j] - li * wij);
    }}
    /* weight norms and the fault checks of nnbc.kernels.nn.nn_step (same order) */
    nw = nnbc_dot(s->W, s->W, NNBC_N1);
    nwi = nnbc_dot(s->Wi, s->Wi, NNBC_N2);
    s->diag[0] = u - r;
    s->diag[1] = tau_hat;
    if (!(isfinite(nw) && isfinite(nwi) && isfinite(u) && isfinite(dedt))) {{
        *fault = NNBC_FAULT_STATE;
        return u;
    }}
    if (nw > NNBC_WMAX * NNBC_WMAX || nwi > NNBC_WMAX * NNBC_WMAX) {{
        *fault = NNBC_FAULT_WEIGHTS;
        return u;
    }}
    *fault = NNBC_FAULT_NONE;
    return u;"""
    decl = ("    nnbc_real raw, dedt, x1, x1n, x2n, wnn, u, x, ax, rmax, scale, xn, nn1, "
            f"tau_hat, cw, lw, ci, li, nw, nwi{decl_extra};\n"
            + ("    nnbc_real rf;\n" if arf_line else "")
            + ("    nnbc_real E;\n" if e_line else "")
            + ("    nnbc_real arf;\n" if arf_line else "")
            + ("    nnbc_real ee;\n" if law == Law.TRACKING else "")
            + "    int j;\n")
    est = [("null_bias", "the learned null-bias command c + w_NN of the last sample",
            "NNBC_BIAS + s->wnn_prev"),
           ("wnn", "w_NN, NN2's output (eq. 11) of the last sample", "s->wnn_prev"),
           ("tau_hat", "NN1's dead-zone estimate tau_hat of the last sample", "s->diag[1]")]
    extra = {"tanh": "small" if (fast and small) else ("full" if fast else "libm"),
             "law": _LAW_NAMES[law], "n1": n1, "n2": n2}
    return fields, init, decl, body, est, ("compensation", "tau_hat"), extra


def generate(scenario, compensator_name: str, real: str = "double", seed: int = 0) -> dict:
    """The C library of one loop of ``scenario`` with ``compensator_name``.

    Parameters
    ----------
    scenario : nnbc.scenario.spec.Scenario
        The plant (identified model), lead and command limits come from it, the
        compensator and its options from ``scenario.compensators[compensator_name]``.
    compensator_name : str
        One of the scenario's compensators (not ``oracle-inverse``).
    real : {"double", "float"}
        The scalar type of the generated code.
    seed : int
        Seeds the initial weights (the draw of a run with this seed).

    Returns
    -------
    dict
        ``{file name: text}``: ``nnbc_ctrl.h``, ``nnbc_ctrl.c``, ``README.md`` and
        ``nnbc_export.json`` (what was exported, for ``nnbc verify-c``).
    """
    if real not in REALS:
        raise ExportError(f"'double' or 'float', got {real!r}", source="--real")
    pk = pack_controller(scenario, compensator_name, seed)
    return generate_packed(pk, real, scenario_info={"name": scenario.name,
                                                   "source": scenario.source,
                                                   "doc": scenario.doc})


def generate_packed(pk: Packed, real: str, scenario_info: dict | None = None) -> dict:
    """:func:`generate` from :func:`pack_controller`'s output."""
    c = _Consts(real)
    b0, b1, a1 = pk.lead
    c.add("NNBC_LEAD_B0", b0, "lead numerator b0 (Tustin), Lead.discrete")
    c.add("NNBC_LEAD_B1", b1, "lead numerator b1 (Tustin), Lead.discrete")
    c.add("NNBC_LEAD_A1", a1, "lead denominator a1 (Tustin), Lead.discrete")
    c.add("NNBC_FALLBACK_BIAS", pk.null_bias,
          "identified zone centre: the degraded-mode bias after a fault")
    lo, hi = pk.u_limits
    if math.isfinite(lo):
        c.add("NNBC_U_MIN", lo, "command lower limit (plant.u_min)")
    if math.isfinite(hi):
        c.add("NNBC_U_MAX", hi, "command upper limit (plant.u_max)")
    extra = {}
    if pk.kind == Kind.CONSTANT_BIAS:
        parts = _gen_constant_bias(pk, c)
    elif pk.kind == Kind.LEAD_INTEGRAL:
        parts = _gen_lead_integral(pk, c)
    elif pk.kind == Kind.ADAPTIVE:
        parts = _gen_adaptive(pk, c)
    elif pk.kind == Kind.ZONE:
        parts = _gen_zone(pk, c)
    else:
        parts = _gen_nn(pk, c)
        extra = parts[6]
    fields, init, decl, body, est, diag_names = parts[:6]
    needs_tanh_small = extra.get("tanh") == "small"
    needs_tanh_full = extra.get("tanh") == "full"
    needs_dot = pk.kind == Kind.NN
    helpers = ""
    if needs_tanh_small or needs_tanh_full:
        _tanh_consts(c)
    if needs_tanh_full:
        _tanh_full_consts(c)
        helpers += _TANH_FULL_C
    if needs_tanh_small:
        helpers += _TANH_C
    if needs_dot:
        helpers += _DOT_C
    libm = []
    if pk.kind in (Kind.ADAPTIVE, Kind.ZONE) or extra.get("tanh") == "libm":
        libm.append("tanh" if real == "double" else "tanhf")
    if extra.get("law") == "LAW_SELMIC":
        libm.append("sqrt" if real == "double" else "sqrtf")
    is_float = real == "float"
    fabs_name = "fabsf" if is_float else "fabs"
    clip = []
    if math.isfinite(lo):
        clip.append("    if (u < NNBC_U_MIN) { /* clip to [u_lo, u_hi], closed_loop step 4 */\n"
                    "        u = NNBC_U_MIN;\n    }")
    if math.isfinite(hi):
        clip.append(("    else " if clip else "    ") +
                    "if (u > NNBC_U_MAX) { /* clip, closed_loop step 4 */\n"
                    "        u = NNBC_U_MAX;\n    }")
    clip_c = ("\n".join(clip) if clip else
              "    /* no command limits in the scenario (plant.u_min/u_max): no clip */")
    state_bytes_note = state_bytes(fields, real, extra)
    api_h, api_c = (_WARM_H, _WARM_C) if pk.kind == Kind.ZONE else ("", "")
    header = _header(pk, real, fields, est, diag_names, scenario_info or {}, extra, api_h)
    src = _source(pk, real, c, helpers, decl, body, init, est, clip_c, fabs_name,
                  libm) + api_c
    if is_float:
        src = _floatify(src)
    info = {
        "format": "nnbc-export-c/1",
        "scenario": scenario_info or {},
        "compensator": pk.name,
        "kind": pk.kind,
        "options": pk.options,
        "seed": pk.seed,
        "real": real,
        "ts": pk.ts,
        "u_limits": [None if not math.isfinite(v) else v for v in pk.u_limits],
        "libm": libm,
        "flops_per_step": flops_per_step(pk),
        "state_bytes": state_bytes(fields, real, extra),
        **extra,
    }
    # the fault codes this controller can latch: its compensator step's, the finite-command
    # check's and the input check's
    faults = ({f for f in re.findall(r"NNBC_FAULT_(\w+)", body) if f != "NONE"}
              | {"COMMAND", "POSITION"})
    readme = _readme(pk, real, est, diag_names, scenario_info or {}, extra, libm,
                     info["flops_per_step"], state_bytes_note,
                     sorted(faults, key=FAULTS.get))
    return {"nnbc_ctrl.h": header, "nnbc_ctrl.c": src, "README.md": readme,
            "nnbc_export.json": to_json(info, indent=2, default=str) + "\n"}


def _header(pk, real, fields, est, diag_names, scn, extra, api: str = "") -> str:
    title = f"{pk.name}, seed {pk.seed}, {real}"
    acc = "\n".join(f"/* {what} */\nnnbc_real nnbc_ctrl_{name}(const nnbc_ctrl_state *s);"
                    for name, what, _ in est)
    fl = "\n".join(fields)
    dims = (f"#define NNBC_N1 {extra['n1']} /* NN1 hidden units, p[NP.n1] */\n"
            f"#define NNBC_N2 {extra['n2']} /* NN2 hidden units, p[NP.n2] */\n"
            if extra else "")
    return f"""/* nnbc_ctrl.h: the controller of one loop ({title}), generated by
   nnbc export-c from scenario {scn.get('name', '?')!s} ({scn.get('source', '?')!s}).
   Do not edit: regenerate.  See README.md. */
#ifndef NNBC_CTRL_H
#define NNBC_CTRL_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {{
#endif

/* the scalar type of every signal and state */
typedef {real} nnbc_real;

/* sample time [s] the constants were designed for (a decimal literal: also C++ before
   C++17, which has no hexadecimal floating literals) */
#define NNBC_CTRL_TS {pk.ts!r}{"f" if real == "float" else ""}
{dims}
/* fault codes (nnbc.kernels.classical) */
{_FAULT_DEFS}

/* The whole state of the controller: allocate it statically, initialise it with
   nnbc_ctrl_init, pass it to every nnbc_ctrl_step. */
typedef struct nnbc_ctrl_state nnbc_ctrl_state;
struct nnbc_ctrl_state {{
    nnbc_real lead_z;   /* lead controller state (DF-II transposed), lead_step z[0] */
{fl}
    nnbc_real diag[2];  /* the kernel's diagnostics of the last sample:
                           {diag_names[0]}, {diag_names[1]} */
    nnbc_real r;        /* lead output of the last sample */
    nnbc_real u;        /* command of the last sample (after the clip) */
    int fault;          /* first fault (NNBC_FAULT_*), latched; 0: none */
}};

/* sizeof(nnbc_ctrl_state) */
size_t nnbc_ctrl_state_size(void);

/* reset to the exported initial state (seeded initial weights, zero lead state) */
void nnbc_ctrl_init(nnbc_ctrl_state *s);

/* One sample, in the loop order of docs/model.md: e = ref - y_meas, lead, compensator,
   clip.  Returns the valve command.  Call nnbc_ctrl_init first: a state that has not
   been through it (zeroed static storage included) is not the initial state.  After a
   fault (latched until nnbc_ctrl_init) the step returns the degraded-mode command
   r + {pk.null_bias:.6g} (the constant-bias law at the identified zone centre; see
   README.md). */
nnbc_real nnbc_ctrl_step(nnbc_ctrl_state *s, nnbc_real ref, nnbc_real y_meas);

/* the fault code (0: none) */
int nnbc_ctrl_fault(const nnbc_ctrl_state *s);

/* the bias compensation u - r of the last sample (before the clip) */
nnbc_real nnbc_ctrl_compensation(const nnbc_ctrl_state *s);

/* the kernel's two diagnostics of the last sample, i = 0 ({diag_names[0]}) or
   1 ({diag_names[1]}); 0 for any other i */
nnbc_real nnbc_ctrl_diag(const nnbc_ctrl_state *s, int i);

{acc}

{api}#ifdef __cplusplus
}}
#endif

#endif /* NNBC_CTRL_H */
"""


def _source(pk, real, c, helpers, decl, body, init, est, clip_c, fabs_name, libm) -> str:
    consts = "\n".join(c.lines)
    acc = "\n".join(f"nnbc_real nnbc_ctrl_{name}(const nnbc_ctrl_state *s)\n{{\n"
                    + ("" if "s->" in expr else "    (void)s;\n")
                    + f"    return {expr};\n}}\n" for name, _, expr in est)
    tanh_libm = "tanhf" if real == "float" else "tanh"
    sqrt_name = "sqrtf" if real == "float" else "sqrt"
    init_c = "\n".join(init)
    needs_j = "for (j" in init_c
    return f"""/* nnbc_ctrl.c: generated by nnbc export-c ({pk.name}, seed {pk.seed}, {real}).
   Every block names the paper equation and the Python stage (nnbc.kernels) it is
   written from; the operations and their order are the kernel's.  Build without
   floating-point contraction (-ffp-contract=off) and without fast-math.
   No heap, no recursion, no mutable global state, bounded loops.
   libm functions used: {', '.join(libm) if libm else 'none'} ({fabs_name} and isfinite are
   inline builtins). */
#include "nnbc_ctrl.h"

#include <math.h>

#define NNBC_FABS(x) {fabs_name}(x) /* abs() of the kernels (an inline builtin) */
#define NNBC_TANH_LIBM(x) {tanh_libm}(x) /* math.tanh of the kernels (libm) */
#define NNBC_SQRT(x) {sqrt_name}(x) /* math.sqrt of the kernels */

/* ---- constants: the compensator's pack() output and the loop's design, exact */
{consts}
{helpers}
/* ---- compensator step: returns u, sets *fault (0: none) */
static nnbc_real nnbc_comp_step(nnbc_ctrl_state *s, nnbc_real r, nnbc_real e, int *fault)
{{
{decl}{body}
}}

size_t nnbc_ctrl_state_size(void)
{{
    return sizeof(nnbc_ctrl_state);
}}

void nnbc_ctrl_init(nnbc_ctrl_state *s)
{{
{"    int j;" + chr(10) if needs_j else ""}    s->lead_z = 0.0;
{init_c}
    s->diag[0] = 0.0;
    s->diag[1] = 0.0;
    s->r = 0.0;
    s->u = 0.0;
    s->fault = NNBC_FAULT_NONE;
}}

nnbc_real nnbc_ctrl_step(nnbc_ctrl_state *s, nnbc_real ref, nnbc_real y_meas)
{{
    nnbc_real e, r, u;
    int fault = NNBC_FAULT_NONE;
    if (isfinite(ref) && isfinite(y_meas)) {{
        /* loop step 2: error e = ref[k] - y_m (y_m: the measured position),
           nnbc.kernels.loop.closed_loop */
        e = ref - y_meas;
        /* loop step 3: lead C(s) = K (1 + s/wz)/(1 + s/wp), Tustin, DF-II transposed
           (Section II.C): nnbc.kernels.lead.lead_step */
        r = NNBC_LEAD_B0 * e + s->lead_z;
        s->lead_z = NNBC_LEAD_B1 * e - NNBC_LEAD_A1 * r;
        s->r = r;
    }} else {{
        /* the inputs (not in the Python kernel, whose run stops at a non-finite
           position): a non-finite reference or measurement latches NNBC_FAULT_POSITION
           and touches no state, so the degraded mode below keeps the loop closed from
           the next valid sample; this sample: the degraded mode on the last valid r */
        if (s->fault == NNBC_FAULT_NONE) {{
            s->fault = NNBC_FAULT_POSITION;
        }}
        e = 0.0;
        r = s->r;
    }}
    /* loop step 4: compensator, then the finite-command check of closed_loop */
    if (s->fault == NNBC_FAULT_NONE) {{
        u = nnbc_comp_step(s, r, e, &fault);
        if (fault == NNBC_FAULT_NONE && !isfinite(u)) {{
            fault = NNBC_FAULT_COMMAND;
        }}
        if (fault != NNBC_FAULT_NONE) {{
            s->fault = fault;
        }}
    }}
    if (s->fault != NNBC_FAULT_NONE) {{
        /* degraded mode (not in the Python kernel, which stops the run): the constant
           null-bias law of Fig. 3 at the identified zone centre */
        u = r + NNBC_FALLBACK_BIAS;
        if (!isfinite(u)) {{ /* the lead itself overflowed: restart it from rest */
            u = NNBC_FALLBACK_BIAS;
            s->lead_z = 0.0;
            s->r = 0.0;
        }}
    }}
{clip_c}
    s->u = u;
    return u;
}}

int nnbc_ctrl_fault(const nnbc_ctrl_state *s)
{{
    return s->fault;
}}

nnbc_real nnbc_ctrl_compensation(const nnbc_ctrl_state *s)
{{
    return s->diag[0];
}}

nnbc_real nnbc_ctrl_diag(const nnbc_ctrl_state *s, int i)
{{
    return (i == 0 || i == 1) ? s->diag[i] : 0.0;
}}

{acc}"""


def state_bytes(fields, real: str, extra: dict) -> int:
    """``sizeof(nnbc_ctrl_state)`` for an ABI with natural alignment and 4-byte ``int``
    (x86-64, AArch32 EABI: Cortex-M): the common fields around ``fields``."""
    rs = 8 if real == "double" else 4
    dims = {"NNBC_N1": extra.get("n1", 0), "NNBC_N2": extra.get("n2", 0)}
    items = [("r", 1)]
    for f in fields:
        m = re.match(r"\s*(nnbc_real|int)\s+\w+(?:\[(\w+)\])?;", f)
        if m:
            items.append(("r" if m.group(1) == "nnbc_real" else "i",
                          dims.get(m.group(2), 1) if m.group(2) else 1))
    items += [("r", 2), ("r", 1), ("r", 1), ("i", 1)]
    off = 0
    for kind, n in items:
        size = rs if kind == "r" else 4
        off = (off + size - 1) // size * size + size * n
    return (off + rs - 1) // rs * rs


#: What each fault code means, for the export's README.
FAULT_TEXT = {"COMMAND": "non-finite command", "POSITION": "non-finite ref or y_meas (input)",
              "WEIGHTS": "weight norm beyond the bound", "STATE": "non-finite compensator state"}


def _readme(pk, real, est, diag_names, scn, extra, libm, flops, state_note,
            faults) -> str:
    acc = "\n".join(f"- `nnbc_real nnbc_ctrl_{name}(const nnbc_ctrl_state *s)`: {what}"
                    for name, what, _ in est)
    lo, hi = pk.u_limits
    lim = ("none (the scenario sets no plant.u_min/u_max)"
           if not (math.isfinite(lo) or math.isfinite(hi)) else f"[{lo:g}, {hi:g}]")
    float_note = ("With `float`, `nnbc verify-c` compares the metrics with the band the "
                  "double kernel spans\nwhen the measured position carries binary32's "
                  "rounding (docs/embedded.md, \"Targets\").\n" if real == "float" else "")
    nn = ""
    if extra:
        nn = (f"\nNN: law {extra['law']}, n1 = {extra['n1']}, n2 = {extra['n2']}, tanh: "
              f"{extra['tanh']} (`small`: every pre-activation is below 0.625 for these "
              "seeded weights, so only the rational branch of nnbc.kernels.fasttanh runs, "
              "the same bits).\n")
    fl = "\n".join(f"| {k} | {v} |" for k, v in flops.items())
    warm = ("\n- `int nnbc_ctrl_init_estimates(nnbc_ctrl_state *s, nnbc_real edge_lo, "
            "nnbc_real edge_hi)`:\n  a warm start. `nnbc_ctrl_init`, then the learned "
            "zone starts from `edge_lo`, `edge_hi`\n  (e.g. read with the accessors above "
            "and saved in non-volatile memory before\n  power-down, so the null bias "
            "learned in one flight is not learned again in the next);\n  the same as "
            "nn-zone's options `a_init`, `b_init` in nnbc. Returns 0, or -1 (and leaves the"
            "\n  plain init) if the values are not finite, not ordered or outside the "
            "projection\n  set (the identified edges -+ span, width >= wmin): a corrupted "
            "store cannot start it\n  outside what it could learn."
            if pk.kind == Kind.ZONE else "")
    fault_list = ", ".join(f"{FAULTS[f]} ({FAULT_TEXT[f]})" for f in faults)
    libm_note = ("" if not libm else
                 " (newlib's `tanh` also links `expm1` and may set `errno`, the C "
                 "library's one writable global; its run time depends on the argument)")
    units = ("the plant's output units\n  (LVDT units: the identified model's output, "
             "docs/model.md)")
    return f"""# nnbc controller export: {pk.name}, seed {pk.seed}, {real}

Generated by `nnbc export-c` from scenario `{scn.get('name', '?')}`
(`{scn.get('source', '?')}`). Do not edit the C: regenerate it.

## Interface (`nnbc_ctrl.h`)

```c
nnbc_ctrl_state st;                    /* static storage; no heap anywhere */
nnbc_ctrl_init(&st);                   /* seeded initial weights, zero states */
u = nnbc_ctrl_step(&st, ref, y_meas);  /* once per sample */
```

- `typedef {real} nnbc_real;` every argument, state and constant is `{real}`.
- `size_t nnbc_ctrl_state_size(void)`: `sizeof(nnbc_ctrl_state)`, the whole state:
  {state_note} bytes on x86-64 and Cortex-M (natural alignment, 4-byte `int`; other ABIs
  may pad differently: the function tells).
- `nnbc_real nnbc_ctrl_step(nnbc_ctrl_state *s, nnbc_real ref, nnbc_real y_meas)`:
  `ref` the position reference, `y_meas` the measured (LVDT) position of this sample,
  both in {units};
  returns the EHSV command `u` in the model's command units (the valve input of the
  identified model, whose null bias, the zone centre, is {pk.null_bias:.6g}). Scale the
  ADC reading and the DAC value to these units as the identification data were.
  Order (docs/model.md, nnbc.kernels.loop.closed_loop): `e = ref - y_meas`; lead
  `r`; compensator `u`; clip to the command limits ({lim}).
- `int nnbc_ctrl_fault(const nnbc_ctrl_state *s)`: 0, or the first fault; this
  controller can latch {fault_list}.
  The Python simulation stops a run at a fault; the C step instead latches the code and,
  until `nnbc_ctrl_init` is called again, returns the degraded-mode command
  `r + {pk.null_bias:.6g}`: the constant-bias law at the identified zone centre, with
  the lead still running, so the loop stays closed (the bias itself, and the lead
  restarted from rest, if `r` overflows). A non-finite `ref` or `y_meas` (fault 2) is
  checked before anything is updated: that sample returns the degraded-mode command on
  the last valid `r`, and the next valid samples run the degraded mode. The application
  decides what a fault means (e.g. switch to the backup channel, or re-initialise after a
  sensor glitch, which discards what was learned).
- `nnbc_real nnbc_ctrl_compensation(const nnbc_ctrl_state *s)`: `u - r` of the last
  sample before the clip (the simulation's diagnostic `{diag_names[0]}`).
{acc}{warm}

## Sample time and calling from an interrupt

The constants are designed for Ts = {pk.ts:g} s ({1 / pk.ts:g} Hz): call
`nnbc_ctrl_step` exactly once per sample, e.g. from the timer interrupt that follows the
position ADC conversion, and write the returned command to the valve DAC:

```c
static nnbc_ctrl_state ctrl;           /* nnbc_ctrl_init(&ctrl) at start-up */
void TIMER_IRQHandler(void) {{
    nnbc_real y = lvdt_read();         /* this sample's measured position */
    dac_write(nnbc_ctrl_step(&ctrl, reference(), y));
}}
```

Call `nnbc_ctrl_init` before the first step: a state that has not been through it is
not the initial state (zeroed static storage gives other commands, without a fault).
Reading the estimates or the fault from a lower-priority context: copy them with the
interrupt masked (each accessor reads the state the ISR writes). The state can be
copied (`memcpy`) and the copy continues exactly, within one build; its layout is the
compiler's, so it is no storage format across builds or firmware versions.

The step has no loops whose length depends on data, no heap, no recursion and no
global mutable state (the state is the caller's struct; the tables are `static const`),
so its execution time is bounded; it is reentrant for distinct states.
libm functions it calls: {', '.join(libm) if libm else 'none'}{libm_note}.
**Build without floating-point contraction and fast-math (`-ffp-contract=off`,
no `-ffast-math`)**: with `double`, the step is then bit-identical to nnbc's compiled
kernel (`nnbc verify-c`). GCC contracts by default (`-ffp-contract=fast` outside ISO
mode) and ignores `#pragma STDC FP_CONTRACT`: a default Cortex-M7 build emits fused
multiply-adds and its commands differ from nnbc's in the last bits.
{float_note}{nn}
## What the numbers are

Every constant in `nnbc_ctrl.c` is the compensator's `pack()` output for the scenario's
identified plant, its lead design and Ts (`nnbc.sim.simulate.Loop` builds the same
arrays for `nnbc run`), with the random initial weights drawn for seed {pk.seed}, as an
exact hexadecimal literal followed by its decimal value.  Options of the compensator:

```
{to_json(pk.options, default=str)}
```

Floating-point operations per step (+ - * / sqrt, counted on the generated code stage by
stage; comparisons, |x| and negation not counted):

| stage | flops |
|---|---|
{fl}
"""


def write_export(files: dict, out_dir, command: str = "nnbc export-c") -> list:
    """Write the generated files into ``out_dir`` as one output transaction
    (:class:`nnbc.fileio.OutputTransaction`: built in a temporary sibling folder with a
    ``manifest.json`` recording ``command``, swapped in whole; a folder nnbc did not write
    is refused); returns the paths of the files."""
    from pathlib import Path

    from nnbc.fileio import OutputTransaction, atomic_write_text

    out = Path(out_dir)
    with OutputTransaction(out, command) as tx:
        for name, text in files.items():
            atomic_write_text(tx.path / name, text)
    return [out / name for name in files]
