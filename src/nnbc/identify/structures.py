"""Model structures and blocks of the Hammerstein-Wiener identification.

Model class (output-error form, like the paper's eq. 2), for experiment ``e``::

    u --> w = f_in(u - u0) --> x = B(q)/F(q) q^-nk w  (initial state z_e) --> y = f_out(x)

with ``B(q) = b1 + b2 q^-1 + ... + b_nb q^-(nb-1)`` and ``F(q) = 1 + f1 q^-1 + ... +
f_nf q^-nf`` (optionally ``F = (1 - q^-1) F'``, an exact integrator).  ``z_e`` is the
initial state of the linear block (DF-II transposed, ``scipy.signal.lfilter``'s ``zi``),
one per experiment; ``u0`` an input offset, ``y0`` an output offset.

Normalisation (the scale of ``x`` is free between ``G`` and ``f_out``): a polynomial
output map has its linear coefficient fixed to 1 (``y = c_d x^d + ... + c2 x^2 + x + c0``,
``c0`` is the output offset); a piecewise-linear output map has fixed breakpoints
(quantiles of the initial ``x``) and free values (they hold the offset); the output
saturation is ``y = clip(x + y0, lo, hi)`` (rails in output units); ``none`` is
``y = x + y0``.  A polynomial input map has ``w = v + p2 v^2 + ...`` (``v = u - u0``,
linear coefficient 1, no constant); a piecewise-linear input map has fixed breakpoints
(quantiles of ``u``) and is the identity at its two end breakpoints.  Dead zone and
saturation have unit slope (their edges hold the input offset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from nnbc.errors import InputError
from nnbc.model.plant import HWModel

IN_KINDS = ("none", "deadzone", "saturation", "pwl", "poly")
OUT_KINDS = ("none", "saturation", "pwl", "poly")


def parse_nl(spec: str, side: str) -> tuple[str, int]:
    """``"deadzone"``, ``"poly2"``, ``"pwl5"`` ... -> (kind, degree or breakpoints).

    Parameters
    ----------
    spec : str
        Block name, with the degree (``polyN``, N >= 1) or number of breakpoints
        (``pwlN``, N >= 2) appended.
    side : {"input", "output"}

    Returns
    -------
    (str, int)
    """
    s = str(spec).strip().lower()
    allowed = IN_KINDS if side == "input" else OUT_KINDS
    for kind in sorted(allowed, key=len, reverse=True):
        if s.startswith(kind):
            rest = s[len(kind):]
            if kind in ("none", "deadzone", "saturation"):
                if rest:
                    break
                return kind, 0
            if rest == "":
                n = 2 if kind == "poly" else 5
            elif rest.isdigit():
                n = int(rest)
            else:
                break
            if kind == "poly" and not 1 <= n <= 9:
                break
            if kind == "pwl" and not 2 <= n <= 50:
                break
            return kind, n
    raise InputError(f"unknown nonlinearity {spec!r} (expected one of "
                     f"{', '.join(k + ('N' if k in ('pwl', 'poly') else '') for k in allowed)};"
                     f" poly 1-9, pwl 2-50)", source=f"--{side}-nl")


def nonlinear_output(kind: str, n: int) -> bool:
    """Whether the output map is nonlinear in ``x`` (an input offset then matters)."""
    return kind in ("saturation", "pwl") or (kind == "poly" and n >= 2)


@dataclass(frozen=True)
class Structure:
    """One Hammerstein-Wiener structure: ``input_nl / OE(nb, nf, nk) / output_nl``."""

    nb: int
    nf: int
    nk: int
    input_nl: str = "deadzone"
    output_nl: str = "poly2"
    integrator: bool = False

    def __post_init__(self):
        if self.nb < 1 or self.nf < 0 or self.nk < 0:
            raise InputError(f"need nb >= 1, nf >= 0, nk >= 0, got "
                             f"{self.nb} {self.nf} {self.nk}", source="--orders")
        if self.integrator and self.nf < 1:
            raise InputError("needs nf >= 1", source="--integrator")
        parse_nl(self.input_nl, "input")
        parse_nl(self.output_nl, "output")

    @property
    def n_lin(self) -> int:
        return self.nb + self.nf - (1 if self.integrator else 0)

    @property
    def n_state(self) -> int:
        """Length of the linear block's state (lfilter's ``zi``)."""
        return max(self.nk + self.nb, self.nf + 1) - 1

    def label(self) -> str:
        s = f"{self.input_nl}/oe({self.nb},{self.nf},{self.nk})/{self.output_nl}"
        return s + ("+int" if self.integrator else "")

    def nested_in(self, other: "Structure") -> bool:
        """Whether every model of ``self`` is also a model of ``other`` (same blocks and
        delay, no more numerator/denominator terms, polynomial degrees not higher; an
        affine output map, ``none`` or ``poly1``, inside a polynomial or pwl one; no
        input map inside a polynomial one)."""
        if (self.nk, self.integrator) != (other.nk, other.integrator) or self == other:
            return False
        if self.nb > other.nb or self.nf > other.nf:
            return False
        for a, b, side in ((self.input_nl, other.input_nl, "input"),
                           (self.output_nl, other.output_nl, "output")):
            ka, na = parse_nl(a, side)
            kb, nbb = parse_nl(b, side)
            if ka == kb and (ka != "pwl" or na == nbb) and na <= nbb:
                continue
            # an affine output y = x + c0 (none, poly1) is a polynomial with linear
            # coefficient 1, and a pwl with free values at fixed breakpoints
            # (linear extrapolation) holds it: values = breakpoints + c0
            if side == "output" and (ka == "none" or (ka == "poly" and na == 1)) \
                    and kb in ("poly", "pwl"):
                continue
            if ka == "none" and kb == "poly" and side == "input":
                continue
            return False
        return True


def _strictly_increasing(bp: np.ndarray, span: float) -> np.ndarray:
    bp = np.array(bp, dtype=float)
    eps = 1e-9 * (span if span > 0 else 1.0)
    for i in range(1, bp.size):
        if bp[i] <= bp[i - 1]:
            bp[i] = bp[i - 1] + eps
    return bp


class Param:
    """Packs/unpacks the parameter vector of one structure.

    Layout: ``[input block | u0 | B, F | output block | y0 | z_1 ... z_E]`` (the
    bracketed parts that a structure does not have are absent).

    Parameters
    ----------
    st : Structure
    u : ndarray
        Estimation input (all experiments): ranges and pwl breakpoints.
    y : ndarray
        Estimation output: output-saturation bounds.
    n_exp : int
        Number of estimation experiments (one initial state each).
    x_ref : ndarray, optional
        Linear-block output of the starting model (pwl output breakpoints).
    offsets, init_state : bool
        Estimate the input/output offsets (where they are not redundant) and the
        initial states.
    """

    def __init__(self, st: Structure, u: np.ndarray, y: np.ndarray | None = None,
                 n_exp: int = 1, x_ref: np.ndarray | None = None, offsets: bool = True,
                 init_state: bool = True):
        self.st = st
        self.in_kind, self.in_n = parse_nl(st.input_nl, "input")
        self.out_kind, self.out_n = parse_nl(st.output_nl, "output")
        self.umin, self.umax = float(np.min(u)), float(np.max(u))
        span = (self.umax - self.umin) or 1.0
        if self.in_kind == "pwl":
            self.in_bp = _strictly_increasing(np.quantile(u, np.linspace(0, 1, self.in_n)), span)
        if self.out_kind == "pwl":
            xr = u if x_ref is None else x_ref
            self.out_bp = _strictly_increasing(np.quantile(xr, np.linspace(0, 1, self.out_n)),
                                               float(np.ptp(xr)) or 1.0)
        yy = u if y is None else y
        self.ymin, self.ymax = float(np.min(yy)), float(np.max(yy))
        yspan = (self.ymax - self.ymin) or 1.0
        self.n_in = {"none": 0, "deadzone": 2, "saturation": 2,
                     "pwl": max(self.in_n - 2, 0), "poly": max(self.in_n - 1, 0)}[self.in_kind]
        # an input offset matters before a nonlinear output map, and always before an
        # integrator (a constant input becomes a ramp); with an integrator the
        # saturation and pwl inputs get it after their block (w = f_in(u) - u0), the
        # none and poly inputs before (w = f_in(u - u0)); a dead zone's edges hold it
        # (its zero band is where the integrator stands still)
        self.has_u0 = bool(offsets and (
            (self.in_kind in ("none", "poly") and nonlinear_output(self.out_kind, self.out_n))
            or (st.integrator and self.in_kind != "deadzone")))
        self.u0_after = self.has_u0 and self.in_kind in ("saturation", "pwl")
        #: the output map's estimation range of x (:meth:`freeze`): a polynomial output
        #: is continued linearly (its edge slope) outside it; ``None`` while fitting
        self.x_range: tuple | None = None
        self.n_out = {"none": 0, "saturation": 2, "poly": self.out_n,
                      "pwl": self.out_n}[self.out_kind]
        self.has_y0 = bool(offsets and self.out_kind in ("none", "saturation"))
        self.n_exp = int(n_exp)
        self.nz = st.n_state if init_state else 0
        self.i_u0 = self.n_in
        self.i_lin = self.i_u0 + int(self.has_u0)
        self.i_out = self.i_lin + st.n_lin
        self.i_y0 = self.i_out + self.n_out
        self.i_z = self.i_y0 + int(self.has_y0)
        self.n = self.i_z + self.n_exp * self.nz
        lo = np.full(self.n, -np.inf)
        hi = np.full(self.n, np.inf)
        if self.in_kind in ("deadzone", "saturation"):
            lo[0], hi[0] = self.umin, self.umax
            lo[1], hi[1] = 1e-9 * span, span
        if self.has_u0 and not self.u0_after:
            lo[self.i_u0], hi[self.i_u0] = self.umin - span, self.umax + span
        if self.out_kind == "saturation":
            j = self.i_out
            lo[j], hi[j] = self.ymin - yspan, self.ymax
            lo[j + 1], hi[j + 1] = 1e-9 * yspan, 3 * yspan
        self.bounds = (lo, hi)

    @property
    def n_model(self) -> int:
        """Parameters of the model itself (without the initial states)."""
        return self.i_z

    # --- pieces of theta
    def p_in(self, th):
        return th[: self.n_in]

    def u0(self, th) -> float:
        return float(th[self.i_u0]) if self.has_u0 else 0.0

    def y0(self, th) -> float:
        if self.has_y0:
            return float(th[self.i_y0])
        if self.out_kind == "poly":
            return float(th[self.i_y0 - 1])
        return 0.0

    def p_lin(self, th):
        return th[self.i_lin: self.i_out]

    def p_out(self, th):
        return th[self.i_out: self.i_y0]

    def zi(self, th, e: int) -> np.ndarray:
        if self.nz == 0:
            return np.zeros(self.st.n_state)
        return np.asarray(th[self.i_z + e * self.nz: self.i_z + (e + 1) * self.nz], dtype=float)

    def edges(self, th) -> tuple[float, float]:
        if self.in_kind in ("deadzone", "saturation"):
            return float(th[0]), float(th[0] + th[1])
        return math.nan, math.nan

    def rails(self, th) -> tuple[float, float]:
        if self.out_kind == "saturation":
            j = self.i_out
            return float(th[j]), float(th[j] + th[j + 1])
        return math.nan, math.nan

    def input_params(self, th) -> np.ndarray:
        p = self.p_in(th)
        if self.in_kind in ("deadzone", "saturation"):
            return np.array([p[0], p[0] + p[1]])
        if self.in_kind == "pwl":
            vals = np.concatenate([[self.in_bp[0]], p, [self.in_bp[-1]]])
            return np.concatenate([self.in_bp, vals])
        if self.in_kind == "poly":
            return np.concatenate([p, [1.0, 0.0]])
        return np.zeros(0)

    def lin(self, th) -> tuple[np.ndarray, np.ndarray]:
        q = self.p_lin(th)
        st = self.st
        b = q[: st.nb]
        f = np.concatenate([[1.0], q[st.nb:]])
        if st.integrator:
            f = np.convolve([1.0, -1.0], f)
        num = np.concatenate([np.zeros(st.nk), b])
        return num, f

    def output_params(self, th) -> np.ndarray:
        c = self.p_out(th)
        if self.out_kind == "poly":
            # c = [c_d, ..., c_2, c0]; the linear coefficient is fixed to 1
            return np.concatenate([c[:-1], [1.0, c[-1]]])
        if self.out_kind == "pwl":
            return np.concatenate([self.out_bp, c])
        if self.out_kind == "saturation":
            lo, hi = self.rails(th)
            return np.array([lo, hi])
        return np.zeros(0)

    # --- simulation pieces
    def w(self, th, u: np.ndarray) -> np.ndarray:
        if self.in_kind == "poly":
            # continued linearly outside the estimation range of u (the edge slope)
            u0 = self.u0(th)
            return poly_ext(self.input_params(th), u - u0, self.umin - u0, self.umax - u0)
        if self.u0_after:
            return f_in(self.in_kind, self.input_params(th), u) - self.u0(th)
        return f_in(self.in_kind, self.input_params(th), u - self.u0(th) if self.has_u0 else u)

    def freeze(self, x: np.ndarray) -> None:
        """Fix the output map's range to that of the linear-block output ``x`` on the
        data the model was fitted on (a polynomial output continues linearly outside)."""
        if x.size and np.all(np.isfinite(x)):
            self.x_range = (float(np.min(x)), float(np.max(x)))

    def y(self, th, x: np.ndarray) -> np.ndarray:
        if self.out_kind == "poly" and self.x_range is not None:
            out = poly_ext(self.output_params(th), x, *self.x_range)
        else:
            out = f_out(self.out_kind, self.output_params(th), x + self.y0(th)
                        if self.out_kind == "saturation" else x)
        if self.out_kind == "none" and self.has_y0:
            out = out + self.y0(th)
        return out

    def model(self, th, ts: float, name: str = "identified") -> HWModel:
        """The fitted model as an :class:`~nnbc.model.plant.HWModel` (offsets folded
        into its blocks: an input offset into a polynomial input map, an output offset
        into the output map; the output saturation as a 4-point pwl with flat ends)."""
        num, den = self.lin(th)
        ikind, ipar = self.in_kind, self.input_params(th)
        span = (self.umax - self.umin) or 1.0
        if ikind == "poly" and self.n_in > 0:
            # the polynomial continued linearly outside [umin, umax]: a dense pwl (exact
            # at its breakpoints, exactly linear outside the range)
            bp = dense_breakpoints(self.umin, self.umax)
            ikind, ipar = "pwl", np.concatenate([bp, self.w(th, bp)])
        elif self.u0_after:
            a, b = (ipar[0], ipar[1]) if ikind != "pwl" else (None, None)
            u0 = self.u0(th)
            if ikind == "saturation":
                bp = np.array([a - span, a, b, b + span])
                vals = np.array([a, a, b, b]) - u0
            else:
                n = ipar.size // 2
                bp, vals = ipar[:n], ipar[n:] - u0
            ikind, ipar = "pwl", np.concatenate([bp, vals])
        elif self.has_u0:
            u0 = self.u0(th)
            base = ipar if ikind == "poly" else np.array([1.0, 0.0])
            # P(u - u0) as a polynomial in u (highest power first)
            shifted = np.polynomial.Polynomial(base[::-1])(np.polynomial.Polynomial([-u0, 1.0]))
            ipar = shifted.coef[::-1]
            ipar = np.concatenate([np.zeros(base.size - ipar.size), ipar])
            ikind = "poly"
        okind, opar = self.out_kind, self.output_params(th)
        if okind == "saturation":
            lo, hi = opar
            y0 = self.y0(th)
            sp = hi - lo
            opar = np.array([lo - y0 - sp, lo - y0, hi - y0, hi - y0 + sp, lo, lo, hi, hi])
            okind = "pwl"
        elif okind == "poly" and self.out_n >= 2 and self.x_range is not None:
            bp = dense_breakpoints(*self.x_range)
            okind, opar = "pwl", np.concatenate([bp, self.y(th, bp)])
        elif okind == "none" and self.has_y0:
            okind, opar = "poly", np.array([1.0, self.y0(th)])
        return HWModel(ts=float(ts), num=tuple(float(v) for v in num),
                       den=tuple(float(v) for v in den), input_nl=ikind,
                       input_params=tuple(float(v) for v in ipar),
                       output_nl=okind, output_params=tuple(float(v) for v in opar),
                       name=name)


# ============================================================================ blocks
#: Breakpoints inside the range of a polynomial block exported as a pwl.
EXPORT_BREAKPOINTS = 201


def dense_breakpoints(lo: float, hi: float, n: int = EXPORT_BREAKPOINTS) -> np.ndarray:
    """``n`` breakpoints over ``[lo, hi]`` plus one a span beyond each end: a pwl through
    them is exact outside the range for a block that is linear there."""
    span = (hi - lo) or 1.0
    return _strictly_increasing(np.concatenate([[lo - span], np.linspace(lo, hi, n),
                                                [hi + span]]), span)


def poly_ext(par: np.ndarray, x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Polynomial ``par`` (highest power first) inside ``[lo, hi]``, continued linearly
    with its edge slope outside: no blow-up beyond the range it was estimated on."""
    x = np.asarray(x, dtype=float)
    xc = np.clip(x, lo, hi)
    out = np.polyval(par, xc)
    if par.size > 2:
        out = out + np.polyval(np.polyder(par), xc) * (x - xc)
    elif par.size == 2:
        out = out + par[0] * (x - xc)
    return out


def pwl_vec(par: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Vectorised twin of the kernels' pwl map (linear extrapolation beyond the end
    pieces)."""
    n = par.size // 2
    bp, v = par[:n], par[n:]
    i = np.clip(np.searchsorted(bp, x, side="left") - 1, 0, n - 2)
    x0, x1 = bp[i], bp[i + 1]
    return v[i] + (v[i + 1] - v[i]) * (x - x0) / (x1 - x0)


def f_in(kind: str, par: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Input nonlinearity ``kind`` with :class:`~nnbc.model.plant.HWModel` parameters."""
    if kind == "deadzone":
        return np.minimum(u - par[0], 0.0) + np.maximum(u - par[1], 0.0)
    if kind == "saturation":
        return np.clip(u, par[0], par[1])
    if kind == "pwl":
        return pwl_vec(par, u)
    if kind == "poly":
        return np.polyval(par, u)
    return u


def f_out(kind: str, par: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Output nonlinearity ``kind`` (``"saturation"``: ``clip(x, lo, hi)``)."""
    if kind == "poly":
        return np.polyval(par, x)
    if kind == "pwl":
        return pwl_vec(par, x)
    if kind == "saturation":
        return np.clip(x, par[0], par[1])
    return x


def steady_state(num, den, w0: float) -> np.ndarray:
    """lfilter state in equilibrium with a constant input ``w0`` (zero for a model
    with a pole at z = 1, which has no equilibrium)."""
    from scipy.signal import lfilter_zi

    n = max(len(num), len(den)) - 1
    if n == 0:
        return np.zeros(0)
    if abs(np.sum(den)) < 1e-9 * np.sum(np.abs(den)):
        return np.zeros(n)
    b = np.concatenate([num, np.zeros(n + 1 - len(num))])
    a = np.concatenate([den, np.zeros(n + 1 - len(den))])
    try:
        z = lfilter_zi(b, a) * w0
    except (ValueError, np.linalg.LinAlgError):
        return np.zeros(n)
    return z if np.all(np.isfinite(z)) else np.zeros(n)


class Simulator:
    """Fast repeated simulation of one parametrisation on a list of experiments.

    Vectorised (numpy + ``scipy.signal.lfilter``, the same DF-II transposed recursion as
    the package's plant kernel; ``tests/identify/test_identify.py`` checks both agree).
    """

    def __init__(self, par: Param, us: list):
        self.par = par
        self.us = [np.ascontiguousarray(u, dtype=np.float64) for u in us]

    def run(self, th, zis=None) -> np.ndarray:
        """Concatenated output of all experiments (``zis``: initial states to use
        instead of the parameter vector's)."""
        p = self.par
        num, den = p.lin(th)
        n = max(num.size, den.size) - 1
        outs, xs = [], []
        with np.errstate(all="ignore"):
            for e, u in enumerate(self.us):
                w = p.w(th, u)
                zi = p.zi(th, e) if zis is None else zis[e]
                if n:
                    x = lfilter(num, den, w, zi=np.asarray(zi, dtype=float)[:n])[0]
                else:
                    x = lfilter(num, den, w)
                xs.append(x)
                outs.append(p.y(th, x))
        self.x = np.concatenate(xs) if xs else np.zeros(0)
        return np.concatenate(outs) if outs else np.zeros(0)

    def jac(self, th, stride: int = 1) -> np.ndarray:
        """Jacobian ``d yhat / d theta`` (rows: concatenated samples; with ``stride > 1``
        only every ``stride``-th row of the concatenation, as ``run(th)[::stride]``).

        Linear-block and initial-state columns are sensitivity filters (one ``lfilter``
        each at the full rate, numerator columns are shifts of one filtered signal);
        input-block columns filter a finite difference of ``w`` through ``B/F``;
        output-block columns are finite differences of the output map at fixed ``x``
        (on the scored rows only).  About ten times cheaper than a finite-difference
        Jacobian of the whole simulation."""
        p = self.par
        st = p.st
        th = np.asarray(th, dtype=float)
        stride = max(1, int(stride))
        num, den = p.lin(th)
        n_state = max(num.size, den.size) - 1
        blocks = []
        in_idx = list(range(p.n_in)) + ([p.i_u0] if p.has_u0 else [])
        out_idx = list(range(p.i_out, p.i_y0)) + ([p.i_y0] if p.has_y0 else [])
        off = 0
        with np.errstate(all="ignore"):
            for e, u in enumerate(self.us):
                n = u.size
                first = (-off) % stride
                rows = np.arange(first, n, stride)
                off += n
                m = rows.size
                J = np.zeros((m, p.n))
                if m == 0:
                    blocks.append(J)
                    continue
                w = p.w(th, u)
                zi = np.asarray(p.zi(th, e), dtype=float)[:n_state]
                x = lfilter(num, den, w, zi=zi)[0] if n_state else lfilter(num, den, w)
                xr = x[rows]
                y = p.y(th, xr)
                hx = 1e-6 * (float(np.std(x)) or 1.0)
                g = (p.y(th, xr + hx) - p.y(th, xr - hx)) / (2 * hx)

                def shifted(sig, d, rows=rows):
                    col = np.zeros(rows.size)
                    ok = rows >= d
                    col[ok] = sig[rows[ok] - d]
                    return col

                # input block (and input offset): d w, filtered by B/F
                for j in in_idx:
                    h = 1e-7 * max(1.0, abs(th[j]))
                    t2 = th.copy()
                    t2[j] += h
                    dw = (p.w(t2, u) - w) / h
                    J[:, j] = g * lfilter(num, den, dw)[rows]
                # numerator: shifts of w / F
                wf = lfilter([1.0], den, w)
                for j in range(st.nb):
                    J[:, p.i_lin + j] = g * shifted(wf, st.nk + j)
                # denominator (F' with an integrator): -q^-i v / F, v = x or (1 - q^-1) x
                v = x if not st.integrator else np.concatenate([[x[0]], np.diff(x)])
                vf = lfilter([1.0], den, v)
                for i in range(1, st.n_lin - st.nb + 1):
                    J[:, p.i_lin + st.nb + i - 1] = -g * shifted(vf, i)
                # output block (and output offset): differences at fixed x
                for j in out_idx:
                    h = 1e-7 * max(1.0, abs(th[j]))
                    t2 = th.copy()
                    t2[j] += h
                    J[:, j] = (p.y(t2, xr) - y) / h
                # initial state of this experiment
                if p.nz:
                    from nnbc.identify.linear import free_basis

                    fb = free_basis(den, p.nz, n)
                    J[:, p.i_z + e * p.nz: p.i_z + (e + 1) * p.nz] = g[:, None] * fb[rows]
                blocks.append(J)
        J = np.vstack(blocks) if blocks else np.zeros((0, p.n))
        return np.where(np.isfinite(J), J, 0.0)
