"""Hammerstein-Wiener identification from input/output data (paper Section II.B, Fig. 2).

Model class (output-error form, like the paper's eq. 2)::

    u --> f_in(u) = w --> x[k] = B(q)/F(q) w[k - nk] --> y = f_out(x)

with ``B(q) = b1 + b2 q^-1 + ... + b_nb q^-(nb-1)`` and
``F(q) = 1 + f1 q^-1 + ... + f_nf q^-nf`` (optionally ``F = (1 - q^-1) F'``, an exact
integrator).  The parameters minimise the *simulation* error ``y - yhat`` (the model is
run from zero state on the measured input only; no measured output is fed back), with
``scipy.optimize.least_squares``.

Normalisation (the scale of ``x`` is free between ``G`` and ``f_out``): a polynomial
output map has its linear coefficient fixed to 1 (``y = c_d x^d + ... + c2 x^2 + x + c0``);
a piecewise-linear output map has fixed breakpoints (quantiles of the initial ``x``) and
free values.  A polynomial input map has ``w = u + p2 u^2 + ...`` (linear coefficient 1,
no constant); a piecewise-linear input map has fixed breakpoints (quantiles of ``u``) and
is the identity at its two end breakpoints.  Dead zone and saturation have unit slope.

See ``docs/identification.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

from nnbc.errors import NnbcError
from nnbc.model.plant import HWModel


class IdentificationError(NnbcError):
    """A fit that cannot be used: unstable, divergent or not converged."""


# ============================================================================ data
def _check_signal(name: str, col: str, v: np.ndarray) -> np.ndarray:
    v = np.asarray(v)
    if v.dtype.kind not in "fiub":
        raise ValueError(f"{name} column {col!r}: not numeric")
    v = np.asarray(v, dtype=np.float64).reshape(-1) if v.size == max(v.shape, default=0) \
        else None
    if v is None:
        raise ValueError(f"{name} column {col!r}: expected a vector, got a matrix")
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        raise ValueError(f"{name} column {col!r}: non-finite value (NaN/inf) at sample "
                         f"{int(bad[0])}")
    return v


def _read_csv(path: Path, cols: list[str]) -> dict:
    import csv

    with open(path, newline="", encoding="utf-8-sig") as fh:
        rows = list(csv.reader(fh))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise ValueError(f"{path}: empty CSV file")
    header = [h.strip() for h in rows[0]]
    out = {}
    for col in cols:
        if col not in header:
            raise ValueError(f"{path}: no column {col!r} (columns: {', '.join(header)})")
        j = header.index(col)
        vals = []
        for i, r in enumerate(rows[1:]):
            if j >= len(r) or not r[j].strip():
                raise ValueError(f"{path}: column {col!r} is missing a value at sample {i}")
            try:
                vals.append(float(r[j]))
            except ValueError:
                raise ValueError(f"{path}: column {col!r} has non-numeric value {r[j]!r} "
                                 f"at sample {i}") from None
        out[col] = np.asarray(vals, dtype=np.float64)
    return out


def _pick(path, d, names, cols, what: str) -> dict:
    """``{col: d[col]}`` for the named columns of a loaded file; a missing one is a
    one-line error listing the ``what``s (variables, arrays) the file has."""
    raw = {}
    for col in cols:
        if col not in d:
            raise ValueError(f"{path}: no {what} {col!r} ({what}s: {', '.join(names)})")
        raw[col] = d[col]
    return raw


def load_data(path, input_col: str, output_col: str) -> tuple[np.ndarray, np.ndarray]:
    """Read input and output columns from a CSV file with a header row, a MATLAB
    ``.mat`` file (``scipy.io.loadmat``) or a NumPy ``.npz`` archive.

    Raises a one-line :class:`ValueError` naming the file, the column and, for bad
    values, the sample index: missing column, different lengths, NaN/inf, constant
    signal.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such data file")
    ext = path.suffix.lower()
    cols = [input_col, output_col]
    try:
        if ext == ".csv":
            raw = _read_csv(path, cols)
        elif ext == ".mat":
            import scipy.io

            d = scipy.io.loadmat(path)
            raw = _pick(path, d, [k for k in d if not k.startswith("__")], cols, "variable")
        elif ext == ".npz":
            with np.load(path, allow_pickle=False) as d:
                raw = _pick(path, d, list(d.files), cols, "array")
        else:
            raise ValueError(f"{path}: unknown data format {ext!r} (expected .csv, .mat, .npz)")
    except ValueError:
        raise
    except Exception as exc:  # unreadable/corrupt file: one line, not a traceback
        raise ValueError(f"{path}: cannot read data ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    u = _check_signal("input", input_col, raw[input_col])
    y = _check_signal("output", output_col, raw[output_col])
    if u.size != y.size:
        raise ValueError(f"{path}: input {input_col!r} has {u.size} samples but output "
                         f"{output_col!r} has {y.size}")
    for name, col, v in (("input", input_col, u), ("output", output_col, y)):
        if v.size and np.ptp(v) == 0.0:
            raise ValueError(f"{path}: {name} column {col!r} is constant ({v[0]:g})")
    return u, y


# ===================================================================== fit measures
def fit_percent(y, yhat) -> float:
    """Fit as the field reports it: ``100 (1 - ||y - yhat|| / ||y - mean(y)||)``."""
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())))


def rms(e) -> float:
    e = np.asarray(e, dtype=float)
    return float(np.sqrt(np.mean(e * e)))


# ========================================================================= structure
def parse_nl(spec: str, side: str) -> tuple[str, int]:
    """``"deadzone"``, ``"poly2"``, ``"pwl5"`` ... -> (kind, degree or breakpoints)."""
    s = str(spec).strip().lower()
    allowed_in = ("none", "deadzone", "saturation", "pwl", "poly")
    allowed_out = ("none", "pwl", "poly")
    allowed = allowed_in if side == "input" else allowed_out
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
            if kind == "poly" and n < 1:
                break
            if kind == "pwl" and n < 2:
                break
            return kind, n
    raise ValueError(f"--{side}-nl: unknown nonlinearity {spec!r} (expected one of "
                     f"{', '.join(k + ('N' if k in ('pwl', 'poly') else '') for k in allowed)})")


@dataclass(frozen=True)
class Structure:
    nb: int
    nf: int
    nk: int
    input_nl: str = "deadzone"
    output_nl: str = "poly2"
    integrator: bool = False

    def __post_init__(self):
        if self.nb < 1 or self.nf < 0 or self.nk < 0:
            raise ValueError(f"--orders: need nb >= 1, nf >= 0, nk >= 0, got "
                             f"{self.nb} {self.nf} {self.nk}")
        if self.integrator and self.nf < 1:
            raise ValueError("--integrator needs nf >= 1")
        parse_nl(self.input_nl, "input")
        parse_nl(self.output_nl, "output")

    @property
    def n_lin(self) -> int:
        return self.nb + self.nf - (1 if self.integrator else 0)

    def label(self) -> str:
        s = f"{self.input_nl}/oe({self.nb},{self.nf},{self.nk})/{self.output_nl}"
        return s + ("+int" if self.integrator else "")


class _Param:
    """Packs/unpacks a parameter vector for one structure and data set."""

    def __init__(self, st: Structure, u: np.ndarray, x_ref: np.ndarray | None = None):
        self.st = st
        self.in_kind, self.in_n = parse_nl(st.input_nl, "input")
        self.out_kind, self.out_n = parse_nl(st.output_nl, "output")
        self.umin, self.umax = float(np.min(u)), float(np.max(u))
        span = self.umax - self.umin
        if self.in_kind == "pwl":
            self.in_bp = np.quantile(u, np.linspace(0, 1, self.in_n))
            self.in_bp = _strictly_increasing(self.in_bp, span)
        if self.out_kind == "pwl":
            xr = u if x_ref is None else x_ref
            self.out_bp = _strictly_increasing(np.quantile(xr, np.linspace(0, 1, self.out_n)),
                                               float(np.ptp(xr)) or 1.0)
        self.n_in = {"none": 0, "deadzone": 2, "saturation": 2,
                     "pwl": max(self.in_n - 2, 0), "poly": max(self.in_n - 1, 0)}[self.in_kind]
        self.n_out = {"none": 0, "poly": self.out_n, "pwl": self.out_n}[self.out_kind]
        self.n = self.n_in + st.n_lin + self.n_out
        lo = np.full(self.n, -np.inf)
        hi = np.full(self.n, np.inf)
        if self.in_kind in ("deadzone", "saturation"):
            lo[0], hi[0] = self.umin, self.umax
            lo[1], hi[1] = 1e-9 * span, span
        self.bounds = (lo, hi)

    # --- pieces of theta
    def split(self, th):
        i = self.n_in
        j = i + self.st.n_lin
        return th[:i], th[i:j], th[j:]

    def edges(self, th) -> tuple[float, float]:
        if self.in_kind in ("deadzone", "saturation"):
            return float(th[0]), float(th[0] + th[1])
        return math.nan, math.nan

    def input_params(self, th) -> np.ndarray:
        p, _, _ = self.split(th)
        if self.in_kind in ("deadzone", "saturation"):
            return np.array([p[0], p[0] + p[1]])
        if self.in_kind == "pwl":
            vals = np.concatenate([[self.in_bp[0]], p, [self.in_bp[-1]]])
            return np.concatenate([self.in_bp, vals])
        if self.in_kind == "poly":
            return np.concatenate([p, [1.0, 0.0]])
        return np.zeros(0)

    def lin(self, th) -> tuple[np.ndarray, np.ndarray]:
        _, q, _ = self.split(th)
        st = self.st
        b = q[: st.nb]
        f = np.concatenate([[1.0], q[st.nb:]])
        if st.integrator:
            f = np.convolve([1.0, -1.0], f)
        num = np.concatenate([np.zeros(st.nk), b])
        return num, f

    def output_params(self, th) -> np.ndarray:
        _, _, c = self.split(th)
        if self.out_kind == "poly":
            # c = [c_d, ..., c_2, c0]; the linear coefficient is fixed to 1
            return np.concatenate([c[:-1], [1.0, c[-1]]])
        if self.out_kind == "pwl":
            return np.concatenate([self.out_bp, c])
        return np.zeros(0)

    def model(self, th, ts: float, name: str = "identified") -> HWModel:
        num, den = self.lin(th)
        ikind = self.in_kind if self.in_kind != "none" else "none"
        return HWModel(ts=float(ts), num=tuple(float(v) for v in num),
                       den=tuple(float(v) for v in den), input_nl=ikind,
                       input_params=tuple(float(v) for v in self.input_params(th)),
                       output_nl=self.out_kind,
                       output_params=tuple(float(v) for v in self.output_params(th)),
                       name=name)


def _strictly_increasing(bp: np.ndarray, span: float) -> np.ndarray:
    bp = np.array(bp, dtype=float)
    eps = 1e-9 * (span if span > 0 else 1.0)
    for i in range(1, bp.size):
        if bp[i] <= bp[i - 1]:
            bp[i] = bp[i - 1] + eps
    return bp


# ======================================================================= simulation
_BIG = 1e12


def _pwl_vec(par: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Vectorised twin of ``plant._pwl`` (linear extrapolation beyond the end pieces)."""
    n = par.size // 2
    bp, v = par[:n], par[n:]
    i = np.clip(np.searchsorted(bp, x, side="left") - 1, 0, n - 2)
    x0, x1 = bp[i], bp[i + 1]
    return v[i] + (v[i + 1] - v[i]) * (x - x0) / (x1 - x0)


def _f_in(kind: str, par: np.ndarray, u: np.ndarray) -> np.ndarray:
    if kind == "deadzone":
        return np.minimum(u - par[0], 0.0) + np.maximum(u - par[1], 0.0)
    if kind == "saturation":
        return np.clip(u, par[0], par[1])
    if kind == "pwl":
        return _pwl_vec(par, u)
    if kind == "poly":
        return np.polyval(par, u)
    return u


def _f_out(kind: str, par: np.ndarray, x: np.ndarray) -> np.ndarray:
    if kind == "poly":
        return np.polyval(par, x)
    if kind == "pwl":
        return _pwl_vec(par, x)
    return x


class _Simulator:
    """Fast repeated simulation for one parametrisation.

    Vectorised (numpy + ``scipy.signal.lfilter``, the same DF-II transposed recursion as
    ``plant.lin_step``): about 10x faster than ``plant.open_loop_kernel`` for the
    hundreds of evaluations a fit needs.  ``tests/test_identify.py`` checks that both
    give the same output.
    """

    def __init__(self, par: _Param, u: np.ndarray):
        self.par = par
        self.u = np.ascontiguousarray(u, dtype=np.float64)

    def run(self, th) -> np.ndarray:
        p = self.par
        num, den = p.lin(th)
        with np.errstate(all="ignore"):
            w = _f_in(p.in_kind, p.input_params(th), self.u)
            x = lfilter(num, den, w)
            self.x = x
            return _f_out(p.out_kind, p.output_params(th), x)


# ===================================================================== linear init
def _stabilise(f: np.ndarray, rmax: float = 1.0) -> np.ndarray:
    """Reflect poles outside radius ``rmax`` into the unit disc."""
    if f.size <= 1:
        return f
    r = np.roots(f)
    big = np.abs(r) > rmax
    if not np.any(big):
        return f
    r[big] = 1.0 / np.conj(r[big])
    return np.real(np.poly(r))


def _arx(w, y, nb, nf, nk, integrator):
    """Equation-error (ARX) estimate of B, F (F without the integrator factor if
    ``integrator``); used only as a starting point for the output-error fit."""
    if integrator:
        y = np.diff(y, prepend=y[0])
        nfp = nf - 1
    else:
        nfp = nf
    n = y.size
    k0 = max(nfp, nk + nb - 1)
    rows = n - k0
    cols = []
    for i in range(1, nfp + 1):
        cols.append(-y[k0 - i: n - i])
    for j in range(nb):
        d = nk + j
        cols.append(w[k0 - d: n - d])
    cols.append(np.ones(rows))
    A = np.column_stack(cols)
    th, *_ = np.linalg.lstsq(A, y[k0:], rcond=None)
    f = np.concatenate([[1.0], th[:nfp]])
    f = _stabilise(f, 0.999)
    b = th[nfp: nfp + nb]
    return b, f


def _linear_init(w, y, nb, nf, nk, integrator):
    """Starting linear block for the output-error fit: equation-error (ARX) estimates on
    the raw data and on data low-pass prefiltered (2nd-order Butterworth, cut-offs from
    Nyquist down to 1/300 of it), each made stable and scored by its *simulation* error
    (with the best constant offset); the best one is returned.  Prefiltering matters
    for fast-sampled noisy data, where raw ARX is swamped by the noise."""
    from scipy.signal import butter, sosfiltfilt

    best = None
    for frac in (None, 0.3, 0.1, 0.03, 0.01, 0.003):
        if frac is None:
            wf, yf = w, y
        else:
            if 10 * frac * y.size < 1:  # not enough samples below the cut-off
                continue
            sos = butter(2, frac, output="sos")
            wf = sosfiltfilt(sos, w)
            yf = sosfiltfilt(sos, y)
        b, f = _arx(wf, yf, nb, nf, nk, integrator)
        F = np.convolve([1.0, -1.0], f) if integrator else f
        with np.errstate(all="ignore"):
            xs = lfilter(np.concatenate([np.zeros(nk), b]), F, w)
            e = y - xs
            cost = float(np.sum((e - e.mean()) ** 2))
        if np.isfinite(cost) and (best is None or cost < best[0]):
            best = (cost, b, f)
    if best is None:
        return np.zeros(nb), np.concatenate([[1.0], np.zeros(nf - (1 if integrator else 0))])
    return best[1], best[2]


def _separable_b(w, y, F, nb, nk):
    """Output-error optimal ``B`` and offset for a given denominator ``F`` (the
    simulated output ``B/F w + c`` is linear in ``B, c``); returns (b, c, cost)."""
    with np.errstate(all="ignore"):
        wf = lfilter([1.0], F, w)
    if not np.all(np.isfinite(wf)) or np.max(np.abs(wf)) > 1e150:
        return None
    n = w.size
    cols = []
    for j in range(nb):
        d = nk + j
        c = np.zeros(n)
        c[d:] = wf[: n - d]
        cols.append(c)
    cols.append(np.ones(n))
    A = np.column_stack(cols)
    th, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ th
    return th[:nb], float(th[nb]), float(r @ r)


#: Real pole values tried for the denominator search.
_POLE_GRID = (-0.99, -0.9, -0.5, 0.0, 0.5, 0.9, 0.99, 0.999, 0.9999, 1.0)


def _denominator_candidates(w, y, nb, nf, nk, integrator, max_combos=250, seed=0):
    """Denominators to start the output-error fit from: combinations of real poles from
    a grid spanning fast to integrating dynamics, plus the (prefiltered) ARX estimate.
    Each is scored with its optimal numerator (:func:`_separable_b`); returns a list
    of (cost, F_reduced) sorted by cost (``F_reduced`` without the integrator factor)."""
    from itertools import combinations_with_replacement

    nfree = nf - (1 if integrator else 0)
    grid = [p for p in _POLE_GRID if not (integrator and p == 1.0)]
    combos = list(combinations_with_replacement(grid, nfree)) if nfree > 0 else [()]
    if len(combos) > max_combos:
        rng = np.random.default_rng(seed)
        idx = rng.choice(len(combos), max_combos, replace=False)
        combos = [combos[i] for i in idx]
    cands = [np.real(np.poly(c)) if c else np.ones(1) for c in combos]
    try:
        cands.append(_linear_init(w, y, nb, nf, nk, integrator)[1])
    except np.linalg.LinAlgError:
        pass
    out = []
    for fr in cands:
        F = np.convolve([1.0, -1.0], fr) if integrator else fr
        r = _separable_b(w, y, F, nb, nk)
        if r is not None and np.isfinite(r[2]):
            out.append((r[2], fr))
    out.sort(key=lambda t: t[0])
    return out


def _lin_theta(st: Structure, b, f) -> np.ndarray:
    return np.concatenate([b, f[1:]])


# ========================================================================== fitting
@dataclass
class StartInfo:
    start: int
    init_edges: tuple
    status: int
    message: str
    nfev: int
    cost: float
    fit_est: float
    stable: bool
    max_pole: float
    edges: tuple

    def as_dict(self):
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass
class IdentResult:
    model: HWModel
    structure: Structure
    n_est: int
    fit_est: float
    fit_val: float
    rms_est: float
    rms_val: float
    converged: bool
    status: int
    message: str
    nfev: int
    max_pole: float
    starts: list = field(default_factory=list)
    yhat: np.ndarray | None = None
    y: np.ndarray | None = None
    u: np.ndarray | None = None
    elapsed: float = 0.0

    def summary(self) -> dict:
        m = self.model
        return {
            "structure": self.structure.label(),
            "orders": [self.structure.nb, self.structure.nf, self.structure.nk],
            "input_nl": self.structure.input_nl,
            "output_nl": self.structure.output_nl,
            "integrator": self.structure.integrator,
            "n_samples": int(self.y.size) if self.y is not None else None,
            "n_estimation": self.n_est,
            "fit_est_percent": self.fit_est,
            "fit_val_percent": self.fit_val,
            "rms_est": self.rms_est,
            "rms_val": self.rms_val,
            "edges": list(m.edges) if m.has_deadzone else None,
            "max_pole_modulus": self.max_pole,
            "converged": self.converged,
            "status": self.status,
            "message": self.message,
            "nfev": self.nfev,
            "elapsed_s": self.elapsed,
            "starts": [s.as_dict() for s in self.starts],
        }


def _least_squares(sim: _Simulator, y, th0, bounds, max_nfev, scale):
    def resid(th):
        yh = sim.run(th)
        with np.errstate(all="ignore"):
            r = (yh - y) / scale
        if not np.all(np.isfinite(r)):
            r = np.where(np.isfinite(r), r, _BIG)
        return np.clip(r, -_BIG, _BIG)

    lo, hi = bounds
    width = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    th0 = np.clip(th0, np.where(np.isfinite(lo), lo + 1e-9 * width, lo),
                  np.where(np.isfinite(hi), hi - 1e-9 * width, hi))
    return least_squares(resid, th0, bounds=bounds, method="trf", x_scale="jac",
                         max_nfev=max_nfev, xtol=1e-10, ftol=1e-10, gtol=1e-10)


def _max_pole(den) -> float:
    den = np.trim_zeros(np.asarray(den, dtype=float), "b")
    if den.size <= 1:
        return 0.0
    return float(np.max(np.abs(np.roots(den))))


def _initial_edges(u: np.ndarray, y: np.ndarray, n_starts: int, rng) -> list:
    """Starting dead-zone edges: a data-driven guess (the input range over which the
    output hardly moves), then quantile-based and random pairs."""
    starts = []
    dy = np.abs(np.diff(y))
    thr = np.quantile(dy, 0.2)
    still = u[:-1][dy <= thr]
    if still.size > 10:
        starts.append((float(np.quantile(still, 0.1)), float(np.quantile(still, 0.9))))
    for q in ((0.4, 0.6), (0.3, 0.7), (0.45, 0.55)):
        starts.append((float(np.quantile(u, q[0])), float(np.quantile(u, q[1]))))
    while len(starts) < n_starts:
        qa, qb = np.sort(rng.uniform(0.1, 0.9, 2))
        if qb - qa < 0.02:
            continue
        starts.append((float(np.quantile(u, qa)), float(np.quantile(u, qb))))
    out = []
    for a, b in starts[: max(n_starts, 1)]:
        if b <= a:
            b = a + 1e-6 * (np.ptp(u) or 1.0)
        out.append((a, b))
    return out


def identify(u, y, ts: float, orders=(2, 3, 3), input_nl: str = "deadzone",
             output_nl: str = "poly2", split: float = 0.5, n_starts: int = 4, seed: int = 0,
             integrator: bool = False, max_nfev: int = 400, probe_nfev: int = 30,
             n_refine: int = 2, pole_tol: float = 1e-3,
             strict: bool = True, name: str = "identified") -> IdentResult:
    """Fit a Hammerstein-Wiener model by minimising the simulation error.

    Parameters
    ----------
    u, y : array_like
        Input and measured output, same length.
    ts : float
        Sample time [s] (stored in the model; the fit itself works in samples).
    orders : (nb, nf, nk)
        Numerator length, denominator order and input delay of the linear block.
    input_nl, output_nl : str
        ``"deadzone"``, ``"saturation"``, ``"pwlN"``, ``"polyN"``, ``"none"`` /
        ``"polyN"``, ``"pwlN"``, ``"none"``.
    split : float
        Fraction of samples (from the start) used for estimation; the rest validates.
        ``split = 1`` uses everything for estimation (no validation fit: NaN).
    n_starts : int
        Number of starts (initial dead-zone edges, or random perturbations of the linear
        initialisation for structures without edges).
    max_nfev, probe_nfev, n_refine : int
        Every start is first run for ``probe_nfev`` evaluations; the ``n_refine`` best
        (lowest cost) are then continued for up to ``max_nfev`` more.
    integrator : bool
        Constrain ``F(q) = (1 - q^-1) F'(q)`` (an exact pole at z = 1).
    pole_tol : float
        A fit with a pole of modulus above ``1 + pole_tol`` is unstable.
    strict : bool
        Raise :class:`IdentificationError` when no start converges to a stable,
        non-divergent model (default); otherwise return the best start anyway with
        ``converged = False``.

    Returns
    -------
    IdentResult
    """
    t0 = time.perf_counter()
    u = np.ascontiguousarray(u, dtype=np.float64).reshape(-1)
    y = np.ascontiguousarray(y, dtype=np.float64).reshape(-1)
    nb, nf, nk = (int(v) for v in orders)
    st = Structure(nb, nf, nk, input_nl, output_nl, bool(integrator))
    if u.size != y.size:
        raise ValueError(f"input has {u.size} samples but output has {y.size}")
    for nm, v in (("input", u), ("output", y)):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise ValueError(f"{nm}: non-finite value at sample {int(bad[0])}")
        if v.size and np.ptp(v) == 0:
            raise ValueError(f"{nm}: constant signal")
    if not 0.0 < split <= 1.0:
        raise ValueError(f"--split: fraction must be in (0, 1], got {split}")
    n = u.size
    n_est = int(round(split * n))
    n_par = _Param(st, u[: max(n_est, 1)]).n
    need = max(10 * n_par, nk + nb + nf + 10 * n_par)
    if n_est < need:
        raise ValueError(f"too few samples for the orders: {n_est} estimation samples, "
                         f"need at least {need} for {n_par} parameters")
    if split < 1.0 and n - n_est < max(nk + nb + nf, 10):
        raise ValueError(f"too few validation samples: {n - n_est}")
    ue, ye = u[:n_est], y[:n_est]
    scale = float(np.std(ye)) or 1.0
    rng = np.random.default_rng(seed)

    in_kind, _ = parse_nl(input_nl, "input")
    out_kind, _ = parse_nl(output_nl, "output")
    has_edges = in_kind in ("deadzone", "saturation")
    lst = Structure(nb, nf, nk, "none", "poly1", st.integrator)

    def w_of(e):
        if e is None:
            return ue.copy()
        return _f_in(in_kind, np.asarray(e, dtype=float), ue)

    def lin_oe(w, fr, nfev):
        """Linear OE (offset, no output curvature) from denominator ``fr``."""
        F = np.convolve([1.0, -1.0], fr) if st.integrator else fr
        sb = _separable_b(w, ye, F, nb, nk)
        b, c0 = (sb[0], sb[1]) if sb is not None else (np.zeros(nb), float(ye.mean()))
        lpar = _Param(lst, w)
        lsim = _Simulator(lpar, w)
        th0 = np.concatenate([_lin_theta(st, b, fr), [c0]])
        try:
            r = _least_squares(lsim, ye, th0, lpar.bounds, nfev, scale)
            return float(r.cost), r.x
        except ValueError:
            return math.inf, th0

    # --- stage 0: the linear block, for a reference input nonlinearity
    if has_edges:
        edge_starts = _initial_edges(ue, ye, max(n_starts, 1), rng)
        if in_kind == "saturation":
            edge_starts.insert(0, (float(np.quantile(ue, 0.02)), float(np.quantile(ue, 0.98))))
        e_ref = edge_starts[0]
    else:
        edge_starts, e_ref = [], None
    w_ref = w_of(e_ref)
    dens = _denominator_candidates(w_ref, ye, nb, nf, nk, st.integrator, seed=seed)
    lin_cands = []
    for _, fr in dens[: max(3, n_starts)]:
        lin_cands.append(lin_oe(w_ref, fr, 2 * probe_nfev))
    # the raw equation-error (ARX) start is always kept: it is exact for noise-free data
    b_arx, f_arx = _arx(w_ref, ye, nb, nf, nk, st.integrator)
    lin_cands.sort(key=lambda t: t[0])
    arx_c = lin_oe(w_ref, f_arx, 2 * probe_nfev)
    refs = [lin_cands[0], arx_c] if lin_cands else [arx_c]
    f_refs = [np.concatenate([[1.0], c[1][nb:-1]]) for c in refs]

    # --- starts: (edges, linear parameters), for each reference denominator
    inits = []
    for f_ref in f_refs:
        F_ref = np.convolve([1.0, -1.0], f_ref) if st.integrator else f_ref
        if has_edges:
            qs = np.linspace(0.05, 0.95, 13)
            qv = np.quantile(ue, qs)
            pairs = [(float(qv[i]), float(qv[j])) for i in range(qs.size)
                     for j in range(i + 1, qs.size)] + [tuple(e) for e in edge_starts]
            scored = []
            for e in pairs:
                r = _separable_b(w_of(e), ye, F_ref, nb, nk)
                if r is not None:
                    scored.append((r[2], e))
            scored.sort(key=lambda t: t[0])
            chosen = [e_ref]
            for _, e in scored:
                if len(chosen) >= max(n_starts, 1):
                    break
                if all(abs(e[0] - c[0]) + abs(e[1] - c[1]) > 1e-9 for c in chosen):
                    chosen.append(e)
            for e in chosen:
                inits.append((e, lin_oe(w_of(e), f_ref, probe_nfev)[1]))
    if not has_edges:
        for _, th in (lin_cands[: max(n_starts, 1)] + [arx_c]):
            inits.append((None, th))

    probes = []
    for i, (e0, th_l) in enumerate(inits):
        lin_fit, c0 = th_l[:-1], float(th_l[-1])
        w = w_of(e0)
        lpar = _Param(lst, w)
        x_lin = _Simulator(lpar, w).run(np.concatenate([lin_fit, [0.0]])).copy()

        # --- full Hammerstein-Wiener fit, a short probe for every start
        par = _Param(st, ue, x_ref=x_lin if np.all(np.isfinite(x_lin)) else None)
        p_in = []
        if has_edges:
            p_in = [e0[0], e0[1] - e0[0]]
        elif in_kind == "pwl":
            p_in = list(par.in_bp[1:-1])
        elif in_kind == "poly":
            p_in = [0.0] * par.n_in
        if out_kind == "poly":
            p_out = [0.0] * (par.out_n - 1) + [c0]
        elif out_kind == "pwl":
            p_out = list(par.out_bp + c0)
        else:
            p_out = []
        th0 = np.concatenate([p_in, lin_fit, p_out]).astype(float)
        sim = _Simulator(par, ue)
        try:
            res = _least_squares(sim, ye, th0, par.bounds, probe_nfev, scale)
        except ValueError:
            continue
        probes.append((float(res.cost), i, e0, par, sim, res))
    if not probes:
        raise IdentificationError(f"{st.label()}: every start gives a non-finite simulation; "
                                  f"try other --orders or another structure")

    # --- continue the most promising starts to convergence
    probes.sort(key=lambda t: t[0])
    starts: list[StartInfo] = []
    best = None
    for rank, (_, i, e0, par, sim, res) in enumerate(probes):
        nfev0 = int(res.nfev)
        if rank < n_refine and res.status == 0:
            res = _least_squares(sim, ye, res.x, par.bounds, max_nfev, scale)
            res.nfev += nfev0
        yh = sim.run(res.x)
        mp = _max_pole(par.lin(res.x)[1])
        stable = bool(np.all(np.isfinite(yh))) and mp <= 1 + pole_tol
        info = StartInfo(start=i, init_edges=tuple(e0) if e0 else (),
                         status=int(res.status), message=str(res.message), nfev=int(res.nfev),
                         cost=float(res.cost),
                         fit_est=fit_percent(ye, yh) if stable else -math.inf,
                         stable=stable, max_pole=mp, edges=par.edges(res.x))
        starts.append(info)
        ok = stable and res.status > 0
        key = (ok, -info.cost)
        if best is None or key > best[0]:
            best = (key, par, res, info)
    starts.sort(key=lambda s: s.start)

    (_, par, res, info) = best
    model = par.model(res.x, ts, name=name)
    full = _Simulator(par, u)
    yhat = full.run(res.x).copy()
    diverged = (not np.all(np.isfinite(yhat))) or (
        np.max(np.abs(yhat - y.mean())) > 100 * max(np.max(np.abs(y - y.mean())), 1e-300))
    converged = info.stable and res.status > 0 and not diverged
    msg = str(res.message)
    if not converged:
        if not info.stable:
            why = (f"unstable fit: pole modulus {info.max_pole:.6g} > 1 + {pole_tol:g}"
                   if math.isfinite(info.max_pole) else "unstable fit: non-finite simulation")
        elif diverged:
            why = "the simulated output diverges on the validation data"
        else:
            why = f"no start converged ({msg}, {res.nfev} evaluations)"
        if strict:
            raise IdentificationError(f"{st.label()}: {why}; try other --orders, more data "
                                      f"or another structure")
        msg = why
    if split < 1.0:
        fit_val = fit_percent(y[n_est:], yhat[n_est:])
        rms_val = rms(y[n_est:] - yhat[n_est:])
    else:
        fit_val = rms_val = math.nan
    return IdentResult(
        model=model, structure=st, n_est=n_est,
        fit_est=fit_percent(ye, yhat[:n_est]), fit_val=fit_val,
        rms_est=rms(ye - yhat[:n_est]), rms_val=rms_val, converged=converged,
        status=int(res.status), message=msg, nfev=int(res.nfev), max_pole=info.max_pole,
        starts=starts, yhat=yhat, y=y, u=u, elapsed=time.perf_counter() - t0)


# ================================================================ closed-loop data
def closed_loop_data(model: HWModel, ref, noise_std: float = 0.0, seed: int = 0,
                     bias: float | None = None, lead=None):
    """Test data from the package's classical loop (:func:`nnbc.simulate.simulate`):
    ``model`` under the lead (default: :func:`controllers.design_lead` on ``model``, the
    loop of ``nnbc reproduce``) plus a constant bias (default: the zone centre), with
    white noise of std ``noise_std`` on the measurement the controller sees.

    Returns ``(u, y_measured, y_true)``: the EHSV command, the measured and the true
    position (the measurement noise is the loop's own, drawn from the seed's noise
    generator).
    """
    from nnbc.compensators.classical import ConstantBias
    from nnbc.model.lead import design_lead
    from nnbc.sim.simulate import rngs, simulate

    ref = np.ascontiguousarray(ref, dtype=np.float64)
    lead = design_lead(model) if lead is None else lead
    res = simulate(model, lead, ConstantBias(bias=bias), ref, noise_std=noise_std, seed=seed)
    if res.diverged:
        raise ValueError(f"closed_loop_data: the loop stopped at t = {res.fault_time} s "
                         f"({res.cause})")
    noise = (rngs(seed)[1].standard_normal(ref.size) * noise_std if noise_std > 0
             else np.zeros(ref.size))
    return res.u.copy(), res.y + noise, res.y.copy()


def random_pulse_train(n: int, ts: float, levels: float = 0.9, hold=(0.3, 0.8),
                       seed: int = 0) -> np.ndarray:
    """Multi-level random pulse train: levels uniform in ``[-levels, levels]`` held for
    uniform random durations in ``hold`` seconds; starts at 0."""
    rng = np.random.default_rng(seed)
    r = np.zeros(n)
    k = int(round(rng.uniform(*hold) / ts / 2))
    while k < n:
        d = int(round(rng.uniform(*hold) / ts))
        r[k: k + d] = rng.uniform(-levels, levels)
        k += d
    return r


def pulse_reference(ts: float, t_end: float = 8.0) -> np.ndarray:
    """+1 from 1 s to 3 s, -1 from 5 s to 7 s, 0 otherwise."""
    t = np.arange(int(round(t_end / ts))) * ts
    return np.where((t >= 1) & (t < 3), 1.0, 0.0) + np.where((t >= 5) & (t < 7), -1.0, 0.0)


# ============================================================================ figure
def plot_fit(result: IdentResult, path=None, title: str | None = None):
    """Fig.-2-style figure: measured and simulated output (estimation | validation),
    residuals below.  Returns the PNG bytes; writes them atomically to ``path`` if given."""
    import io as _io

    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    y, yh = result.y, result.yhat
    ts = result.model.ts
    t = np.arange(y.size) * ts
    fig = Figure(figsize=(8, 5.5), constrained_layout=True)
    ax1, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    ax1.plot(t, y, color="0.3", lw=0.8, label="measured")
    ax1.plot(t, yh, color="C3", lw=0.8, ls="--", label="simulated model")
    ax2.plot(t, y - yh, color="C0", lw=0.6)
    if result.n_est < y.size:
        for ax in (ax1, ax2):
            ax.axvline(t[result.n_est], color="k", lw=0.6, ls=":")
    ax1.set_ylabel("output")
    ax2.set_ylabel("residual")
    ax2.set_xlabel("time [s]" if ts != 1.0 else "sample")
    fv = result.fit_val
    ax1.set_title(title or (f"{result.structure.label()}: fit {result.fit_est:.1f} % (est.)"
                            + (f", {fv:.1f} % (val.)" if math.isfinite(fv) else "")))
    ax1.legend(loc="best", fontsize=8)
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    data = buf.getvalue()
    if path is not None:
        from nnbc.io import atomic_write_bytes

        atomic_write_bytes(path, data)
    return data


# ====================================================================== command line
def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``identify`` subcommand to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "identify", help="identify a Hammerstein-Wiener actuator model from test data",
        description="Fit input nonlinearity -> OE(nb, nf, nk) -> output nonlinearity by "
                    "minimising the simulation error; write a model file nnbc run loads.")
    p.add_argument("data", help="data file: .csv (with header), .mat or .npz")
    p.add_argument("--input", required=True, metavar="COL", help="input column/variable")
    p.add_argument("--output", required=True, metavar="COL", help="output column/variable")
    p.add_argument("--ts", required=True, type=float, metavar="SECONDS", help="sample time")
    p.add_argument("--split", type=float, default=0.5, metavar="FRACTION",
                   help="fraction of samples (from the start) for estimation (default 0.5)")
    p.add_argument("--input-nl", default="deadzone",
                   help="none, deadzone, saturation, pwlN, polyN (default deadzone)")
    p.add_argument("--orders", type=int, nargs=3, default=(2, 3, 3),
                   metavar=("NB", "NF", "NK"), help="linear block orders (default 2 3 3)")
    p.add_argument("--output-nl", default="poly2",
                   help="none, polyN, pwlN (default poly2)")
    p.add_argument("--integrator", action="store_true",
                   help="constrain the linear block to contain a pole at z = 1")
    p.add_argument("--starts", type=int, default=4, help="number of starts (default 4)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", default="identify-out", metavar="DIR",
                   help="output directory (default identify-out)")
    p.set_defaults(func=run_cli)
    return p


def _summary_md(s: dict, cmd: str) -> str:
    lines = [f"# Identification: {s['structure']}", "", f"Command: `{cmd}`", "",
             "| measure | estimation | validation |", "|---|---|---|",
             f"| fit % | {s['fit_est_percent']:.3f} | {s['fit_val_percent']:.3f} |",
             f"| RMS error | {s['rms_est']:.6g} | {s['rms_val']:.6g} |", ""]
    if s["edges"]:
        lines.append(f"Dead-zone edges: a = {s['edges'][0]:.6g}, b = {s['edges'][1]:.6g}")
    lines.append(f"Largest pole modulus: {s['max_pole_modulus']:.6g}; converged: "
                 f"{s['converged']} ({s['message']}, {s['nfev']} evaluations)")
    return "\n".join(lines) + "\n"


def run_cli(args) -> int:
    """Run ``nnbc identify``; returns the exit status (2 on any error, nothing written)."""
    from contextlib import ExitStack

    from nnbc.io import atomic_path
    from nnbc.model.plant import model_to_toml

    try:
        if not (math.isfinite(args.ts) and args.ts > 0):
            raise ValueError(f"--ts: sample time must be positive, got {args.ts}")
        if not 0.0 < args.split <= 1.0:
            raise ValueError(f"--split: fraction must be in (0, 1], got {args.split}")
        parse_nl(args.input_nl, "input")
        parse_nl(args.output_nl, "output")
        Structure(*args.orders, args.input_nl, args.output_nl, args.integrator)
        u, y = load_data(args.data, args.input, args.output)
        res = identify(u, y, args.ts, orders=tuple(args.orders), input_nl=args.input_nl,
                       output_nl=args.output_nl, split=args.split, n_starts=args.starts,
                       seed=args.seed, integrator=args.integrator,
                       name=f"identified-{Path(args.data).stem}")
        s = res.summary()
        cmd = (f"nnbc identify {args.data} --input {args.input} --output {args.output} "
               f"--ts {args.ts:g} --split {args.split:g} --input-nl {args.input_nl} "
               f"--orders {' '.join(map(str, args.orders))} --output-nl {args.output_nl}"
               + (" --integrator" if args.integrator else "")
               + f" --starts {args.starts} --seed {args.seed}")
        fit_table = {k: (v if v is not None else "") for k, v in s.items()
                     if k not in ("starts", "edges", "orders") and not isinstance(v, list)}
        fit_table["data"] = str(args.data)
        toml = model_to_toml(res.model, extra={"fit": fit_table})
        png = plot_fit(res)
        js = json.dumps({**s, "data": str(args.data), "command": cmd}, indent=2,
                        default=float, allow_nan=True)
        md = _summary_md(s, cmd)
        out = Path(args.out)
        files = {"model.toml": toml, "fit.png": png, "summary.json": js, "summary.md": md}
        with ExitStack() as stack:  # all four files or none
            for name, content in files.items():
                tmp = stack.enter_context(atomic_path(out / name))
                if isinstance(content, bytes):
                    tmp.write_bytes(content)
                else:
                    tmp.write_text(content, encoding="utf-8")
    except (ValueError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"nnbc identify: {msg}", file=sys.stderr)
        return 2
    print(f"nnbc identify: {s['structure']}: fit {s['fit_est_percent']:.2f} % (estimation), "
          f"{s['fit_val_percent']:.2f} % (validation); wrote {out}/model.toml, fit.png, "
          f"summary.json, summary.md")
    return 0
