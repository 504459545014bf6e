"""Estimation: multi-start minimisation of the simulation error.

The parameters (blocks, linear block, offsets, one initial state per estimation
experiment) minimise the *simulation* error ``y - yhat`` (the model runs on the measured
input only; no measured output is fed back) with ``scipy.optimize.least_squares``.
See ``docs/identification.md``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from nnbc.errors import InputError, NnbcError
from nnbc.identify.data import Record, plan
from nnbc.identify.linear import arx, denominator_candidates, separable
from nnbc.identify.results import IdentResult, SegmentResult, StartInfo, fit_percent, rms
from nnbc.identify.structures import Param, Simulator, Structure, f_in, parse_nl, steady_state


class IdentificationError(NnbcError):
    """A fit that cannot be used: unstable, divergent or not converged."""


@dataclass(frozen=True)
class Options:
    """Settings of one fit (see :func:`identify`)."""

    n_starts: int = 4
    seed: int = 0
    max_nfev: int = 400
    probe_nfev: int = 30
    n_refine: int = 2
    #: a free pole (not the declared integrator) of modulus above ``1 - pole_tol`` is
    #: unstable: strictly inside the unit circle
    pole_tol: float = 1e-4
    strict: bool = True
    offsets: bool = True
    #: estimate the estimation experiments' initial states; ``None``: yes, except for a
    #: structure with an integrator (see :func:`identify`)
    init_state: bool | None = True
    val_state: str = "steady"
    #: estimate a separate validation record's initial state from its first
    #: ``init_window`` samples only, and leave them out of its metrics (0: off)
    init_window: int = 0
    #: score every ``stride``-th sample in the least squares (1: every sample)
    stride: int = 1

    def init_for(self, st: Structure) -> bool:
        """Whether the initial states of structure ``st`` are estimated."""
        return (not st.integrator) if self.init_state is None else bool(self.init_state)

    def __post_init__(self):
        if self.n_starts < 1:
            raise InputError(f"need at least 1 start, got {self.n_starts}", source="--starts")
        if self.max_nfev < 1:
            raise InputError(f"must be at least 1, got {self.max_nfev}", source="--max-nfev")
        if self.probe_nfev < 1 or self.n_refine < 0:
            raise InputError("probe_nfev >= 1 and n_refine >= 0 needed", source="options")
        if self.init_window < 0:
            raise InputError(f"must be at least 0, got {self.init_window}",
                             source="--init-window")
        if self.val_state not in ("steady", "zero", "estimate"):
            raise InputError(f"expected steady, zero or estimate, got {self.val_state!r}",
                             source="--validation-state")


@dataclass
class Fit:
    """The outcome of :func:`fit_structure` on the estimation experiments."""

    structure: Structure
    par: Param
    theta: np.ndarray
    status: int
    message: str
    nfev: int
    cost: float
    stable: bool
    max_pole: float
    starts: list = field(default_factory=list)
    #: largest modulus of the free poles (all but a declared integrator)
    free_pole: float = math.nan
    warnings: list = field(default_factory=list)
    fit_est: float = math.nan
    elapsed: float = 0.0

    @property
    def budget_hit(self) -> bool:
        return self.status == 0


_BIG = 1e12
#: Termination tolerances of least_squares (xtol, ftol, gtol).
TOL = float(__import__("os").environ.get("NNBC_IDENT_TOL", "1e-10"))


def _least_squares(sim: Simulator, y, th0, bounds, max_nfev, scale, stride: int = 1):
    """Bounded trust-region least squares of the simulation error.  ``stride > 1``
    scores every ``stride``-th sample only (the simulation itself always runs at the full
    rate): a cheaper problem for screening starts on long, densely sampled records."""
    sl = slice(None, None, max(1, int(stride)))
    y_full = y
    y = y[sl]

    def resid(th):
        yh = sim.run(th)[sl]
        with np.errstate(all="ignore"):
            r = (yh - y) / scale
        if not np.all(np.isfinite(r)):
            r = np.where(np.isfinite(r), r, _BIG)
        return np.clip(r, -_BIG, _BIG)

    def jac(th):
        return sim.jac(th, stride) / scale

    lo, hi = bounds
    width = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    th0 = np.clip(th0, np.where(np.isfinite(lo), lo + 1e-9 * width, lo),
                  np.where(np.isfinite(hi), hi - 1e-9 * width, hi))
    res = least_squares(resid, th0, jac=jac, bounds=bounds, method="trf", x_scale="jac",
                        max_nfev=max_nfev, xtol=TOL, ftol=TOL, gtol=TOL)
    if stride > 1:  # the cost on every sample, comparable between starts
        res.cost = 0.5 * float(np.sum(((sim.run(res.x) - y_full) / scale) ** 2))
    return res


def _one_thread():
    """Single-threaded BLAS for the small dense least-squares steps (with threadpoolctl
    installed): on a loaded 2-core machine the threaded SVD is 20x slower."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        from contextlib import nullcontext

        return nullcontext()
    return threadpool_limits(1)


def max_pole(den) -> float:
    """Largest pole modulus of the denominator ``den`` (coefficients of ``z^-k``)."""
    den = np.trim_zeros(np.asarray(den, dtype=float), "b")
    if den.size <= 1:
        return 0.0
    if not np.all(np.isfinite(den)):
        return math.inf
    return float(np.max(np.abs(np.roots(den))))


def free_pole(par: Param, th) -> float:
    """Largest modulus of the poles other than a declared integrator (``F'``)."""
    q = par.p_lin(th)
    return max_pole(np.concatenate([[1.0], q[par.st.nb:]]))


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


def check_size(st: Structure, est: list, opts: Options) -> None:
    """Refuse a structure with too few estimation samples for its parameters."""
    n_est = sum(r.n for r in est)
    par = Param(st, np.concatenate([r.u for r in est]), n_exp=len(est),
                offsets=opts.offsets, init_state=opts.init_for(st))
    need = 10 * par.n + st.nk + st.nb + st.nf
    if n_est < need:
        raise InputError(f"too few samples for the orders: {n_est} estimation samples, "
                         f"need at least {need} for {par.n} parameters "
                         f"(structure {st.label()})", source="--orders")


def fit_structure(est: list, st: Structure, opts: Options | None = None) -> Fit:
    """Fit one structure to the estimation experiments ``est`` (list of
    :class:`~nnbc.identify.data.Record`); BLAS limited to one thread (see
    :func:`_one_thread`).

    Raises
    ------
    IdentificationError
        No start gives a finite simulation.
    """
    with _one_thread():
        return _fit_structure(est, st, opts)


def _fit_structure(est: list, st: Structure, opts: Options | None = None) -> Fit:
    opts = opts or Options()
    t0 = time.perf_counter()
    check_size(st, est, opts)
    nb, nf, nk = st.nb, st.nf, st.nk
    ues = [r.u for r in est]
    yes = [r.y for r in est]
    u_all, y_all = np.concatenate(ues), np.concatenate(yes)
    n_exp = len(est)
    scale = float(np.std(y_all)) or 1.0
    rng = np.random.default_rng(opts.seed)
    in_kind, _ = parse_nl(st.input_nl, "input")
    out_kind, out_n = parse_nl(st.output_nl, "output")
    has_edges = in_kind in ("deadzone", "saturation")
    init_state = opts.init_for(st)
    lst = Structure(nb, nf, nk, "none", "poly1", st.integrator)
    # with an integrator the linear start estimates an input offset too (a constant
    # input is a ramp at the output: no output offset can stand in for it)
    ramp = bool(st.integrator and opts.offsets)
    lpar_args = dict(n_exp=n_exp, offsets=ramp, init_state=init_state)
    nz = st.n_state if init_state else 0
    n_starts, probe_nfev = opts.n_starts, min(opts.probe_nfev, opts.max_nfev)
    stride = max(1, int(opts.stride))

    def w_of(e):
        if e is None:
            return [u.copy() for u in ues]
        return [f_in(in_kind, np.asarray(e, dtype=float), u) for u in ues]

    def lin_oe(ws, fr, nfev):
        """Linear OE (offset, initial states, no output curvature) from ``fr``;
        returns (cost, [u0 | b, f' | c0 | z])."""
        F = np.convolve([1.0, -1.0], fr) if st.integrator else fr
        sb = separable(ws, yes, F, nb, nk, nz, ramp)
        if sb is not None:
            b, c0, zis, d = sb[0], sb[1], sb[2], sb[4]
        else:
            b, c0, zis, d = np.zeros(nb), float(y_all.mean()), [np.zeros(nz)] * n_exp, 0.0
        sumb = float(np.sum(b))
        u0 = [(-d / sumb) if abs(sumb) > 1e-12 else 0.0] if ramp else []
        lpar = Param(lst, np.concatenate(ws), y_all, **lpar_args)
        lsim = Simulator(lpar, ws)
        th0 = np.concatenate([u0, b, fr[1:], [c0], *zis])
        try:
            r = _least_squares(lsim, y_all, th0, lpar.bounds, nfev, scale, stride)
            return float(r.cost), r.x
        except ValueError:
            return math.inf, th0

    # --- stage 0: the linear block, for a reference input nonlinearity
    if has_edges:
        edge_starts = _initial_edges(u_all, y_all, max(n_starts, 1), rng)
        if in_kind == "saturation":
            edge_starts.insert(0, (float(np.quantile(u_all, 0.02)),
                                   float(np.quantile(u_all, 0.98))))
        e_ref = edge_starts[0]
    else:
        edge_starts, e_ref = [], None
    w_ref = w_of(e_ref)
    dens = denominator_candidates(w_ref, yes, nb, nf, nk, nz, st.integrator, seed=opts.seed,
                                  ramp=ramp)
    lin_cands = [lin_oe(w_ref, fr, 2 * probe_nfev) for _, fr in dens[: max(3, n_starts)]]
    # the raw equation-error (ARX) start is always kept: it is exact for noise-free data
    try:
        _, f_arx = arx(w_ref, yes, nb, nf, nk, st.integrator)
    except (np.linalg.LinAlgError, ValueError):
        f_arx = np.concatenate([[1.0], np.zeros(nf - (1 if st.integrator else 0))])
    lin_cands.sort(key=lambda t: t[0])
    arx_c = lin_oe(w_ref, f_arx, 2 * probe_nfev)
    refs = [lin_cands[0], arx_c] if lin_cands else [arx_c]
    nr = int(ramp)
    f_refs = [np.concatenate([[1.0], c[1][nr + nb: nr + st.n_lin]]) for c in refs]

    # --- starts: (edges, linear parameters), for each reference denominator
    inits = []
    if has_edges:
        for f_ref in f_refs:
            F_ref = np.convolve([1.0, -1.0], f_ref) if st.integrator else f_ref
            qs = np.linspace(0.05, 0.95, 13)
            qv = np.quantile(u_all, qs)
            pairs = [(float(qv[i]), float(qv[j])) for i in range(qs.size)
                     for j in range(i + 1, qs.size)] + [tuple(e) for e in edge_starts]
            scored = []
            for e in pairs:
                r = separable(w_of(e), yes, F_ref, nb, nk, nz, ramp)
                if r is not None:
                    scored.append((r[3], e))
            scored.sort(key=lambda t: t[0])
            chosen = [e_ref]
            for _, e in scored:
                if len(chosen) >= max(n_starts, 1):
                    break
                if all(abs(e[0] - c[0]) + abs(e[1] - c[1]) > 1e-9 for c in chosen):
                    chosen.append(e)
            for e in chosen:
                inits.append((e, lin_oe(w_of(e), f_ref, probe_nfev)[1]))
    else:
        for _, th in (lin_cands[: max(n_starts, 1)] + [arx_c]):
            inits.append((None, th))

    probes = []
    for i, (e0, th_l) in enumerate(inits):
        n_lin = st.n_lin
        u0_l, th_l = th_l[:nr], th_l[nr:]
        lin_fit, c0, zis = th_l[:n_lin], float(th_l[n_lin]), th_l[n_lin + 1:]
        ws = w_of(e0)
        lpar = Param(lst, np.concatenate(ws), y_all, **lpar_args)
        x_lin = Simulator(lpar, ws).run(np.concatenate([u0_l, lin_fit, [0.0], zis])).copy()
        par = Param(st, u_all, y_all, n_exp=n_exp,
                    x_ref=x_lin if np.all(np.isfinite(x_lin)) else None,
                    offsets=opts.offsets, init_state=init_state)
        p_in = []
        if has_edges:
            p_in = [e0[0], e0[1] - e0[0]]
        elif in_kind == "pwl":
            p_in = list(par.in_bp[1:-1])
        elif in_kind == "poly":
            p_in = [0.0] * par.n_in
        if out_kind == "poly":
            p_out = [0.0] * (out_n - 1) + [c0]
        elif out_kind == "pwl":
            p_out = list(par.out_bp + c0)
        elif out_kind == "saturation":
            lo, hi = np.quantile(y_all, [0.005, 0.995])
            p_out = [float(lo), float(max(hi - lo, 1e-6 * scale))]
        else:
            p_out = []
        u0_start = float(u0_l[0]) if nr else 0.0
        th0 = np.concatenate([p_in, [u0_start] * int(par.has_u0), lin_fit, p_out,
                              [c0] * int(par.has_y0), zis[: n_exp * par.nz]]).astype(float)
        sim = Simulator(par, ues)
        try:
            res = _least_squares(sim, y_all, th0, par.bounds, probe_nfev, scale, stride)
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
        if rank < opts.n_refine and res.status == 0:
            res = _least_squares(sim, y_all, res.x, par.bounds, opts.max_nfev, scale, stride)
            res.nfev += nfev0
        yh = sim.run(res.x)
        mp = max_pole(par.lin(res.x)[1])
        fp = free_pole(par, res.x)
        stable = bool(np.all(np.isfinite(yh))) and fp <= 1 - opts.pole_tol
        info = StartInfo(start=i, init_edges=tuple(e0) if e0 else (),
                         status=int(res.status), message=str(res.message), nfev=int(res.nfev),
                         cost=float(res.cost),
                         fit_est=fit_percent(y_all, yh) if stable else -math.inf,
                         stable=stable, max_pole=mp, edges=par.edges(res.x))
        starts.append(info)
        # a stable start stopped on its budget beats an unstable one, a converged one both
        key = (stable, res.status > 0, -info.cost)
        if best is None or key > best[0]:
            best = (key, par, res, info, fp)
    starts.sort(key=lambda s: s.start)
    (_, par, res, info, fp) = best
    # the output map's range: x over the data fitted (a polynomial output continues
    # linearly beyond it)
    sim_x = Simulator(par, ues)
    sim_x.run(res.x)
    par.freeze(sim_x.x)
    fit = Fit(structure=st, par=par, theta=np.asarray(res.x, dtype=float),
              status=int(res.status), message=str(res.message), nfev=int(res.nfev),
              cost=float(res.cost), stable=info.stable, max_pole=info.max_pole,
              starts=starts, fit_est=info.fit_est, free_pole=fp)
    _block_warnings(fit, u_all)
    fit.elapsed = time.perf_counter() - t0
    return fit


def _block_warnings(fit: Fit, u_all: np.ndarray) -> None:
    par, th = fit.par, fit.theta
    span = float(np.ptp(u_all)) or 1.0
    if par.in_kind == "deadzone":
        a, b = par.edges(th)
        if b - a < 0.01 * span:
            fit.warnings.append(
                f"dead zone collapsed to an offset: width {b - a:.3g} is "
                f"{100 * (b - a) / span:.2g} % of the input range (a = {a:.6g}, b = {b:.6g}); "
                f"it is not an identified dead zone (try --input-nl none)")
    if par.in_kind == "saturation":
        a, b = par.edges(th)
        if a <= float(np.min(u_all)) and b >= float(np.max(u_all)):
            fit.warnings.append(f"input saturation inactive: limits [{a:.6g}, {b:.6g}] "
                                f"contain the whole input range")
    if fit.budget_hit:
        fit.warnings.append(
            f"the optimiser stopped on its budget ({fit.nfev} evaluations, --max-nfev): "
            f"the fit may not be converged")


def _unusable(fit: Fit, opts: Options) -> str | None:
    if not fit.stable:
        return (f"unstable fit: pole modulus {fit.free_pole:.6g} > 1 - {opts.pole_tol:g}"
                + (" (besides the declared integrator)" if fit.structure.integrator else "")
                if math.isfinite(fit.free_pole) else "unstable fit: non-finite simulation")
    if fit.budget_hit:
        return (f"no start converged within the budget ({fit.message}, {fit.nfev} "
                f"evaluations); raise --max-nfev or pass --no-strict to keep the best start")
    return None


def _state_at(par: Param, th, u, zi, k: int) -> np.ndarray:
    """The linear block's state after ``k`` samples of ``u`` from ``zi``."""
    from scipy.signal import lfilter

    num, den = par.lin(th)
    n = max(num.size, den.size) - 1
    if n == 0 or k == 0:
        return np.asarray(zi, dtype=float)[:n]
    with np.errstate(all="ignore"):
        _, zf = lfilter(num, den, par.w(th, u[:k]), zi=np.asarray(zi, dtype=float)[:n])
    return zf if np.all(np.isfinite(zf)) else np.zeros(n)


def range_warnings(par: Param, th, segments: list, xs: list | None = None) -> list:
    """Warnings naming by how much the simulated input, and for a polynomial or pwl
    output map the linear block's output ``x`` (``xs``, one array per segment), leave
    the range the blocks were estimated on (a polynomial block continues linearly with
    its edge slope there, a pwl block with its end pieces)."""
    out = []

    def check(what, lo, hi, rng, how, source, role):
        span = (rng[1] - rng[0]) or 1.0
        below, above = rng[0] - lo, hi - rng[1]
        if below <= 1e-12 * span and above <= 1e-12 * span:
            return
        parts = []
        if below > 1e-12 * span:
            parts.append(f"{below:.4g} below (min {lo:.6g})")
        if above > 1e-12 * span:
            parts.append(f"{above:.4g} above (max {hi:.6g})")
        worst = max(below, above)
        out.append(f"{role} {what} of {source} leaves the estimation range "
                   f"[{rng[0]:.6g}, {rng[1]:.6g}] by " + " and ".join(parts)
                   + f" ({100 * worst / span:.3g} % of the range); {how}")

    in_how = {"poly": "the polynomial input block continues there with its edge slope",
              "pwl": "the pwl input block continues there with its end pieces"}
    out_how = {"poly": "the polynomial output block continues there with its edge slope",
               "pwl": "the pwl output block continues there with its end pieces"}
    for i, sg in enumerate(segments):
        if sg.u.size and par.in_kind != "none":  # a linear input: nothing to bound
            check("input", float(np.min(sg.u)), float(np.max(sg.u)), (par.umin, par.umax),
                  in_how.get(par.in_kind, f"the {par.in_kind} input block is piecewise "
                                          "linear there"), sg.source, sg.role)
        x = None if xs is None else xs[i]
        nonlin_out = par.out_kind == "pwl" or (par.out_kind == "poly" and par.out_n >= 2)
        rng = par.x_range if nonlin_out else None
        if x is not None and x.size and rng is not None and np.all(np.isfinite(x)):
            check("linear-block output x", float(np.min(x)), float(np.max(x)), rng,
                  out_how[par.out_kind], sg.source, sg.role)
    return out


def _estimate_state(par: Param, th, u, y, z0, scale) -> np.ndarray:
    """Initial state that best fits the measured ``y`` with the model fixed."""
    nz = z0.size
    if nz == 0:
        return z0
    sim = Simulator(par, [u])

    def resid(z):
        with np.errstate(all="ignore"):
            r = (sim.run(th, zis=[z]) - y) / scale
        return np.clip(np.where(np.isfinite(r), r, _BIG), -_BIG, _BIG)

    return least_squares(resid, z0, method="trf", x_scale="jac", max_nfev=200).x


def evaluate(fit: Fit, est: list, full: list, val: list, ts: float, opts: Options | None = None,
             name: str = "identified") -> IdentResult:
    """Simulate the fitted model on the estimation experiments and the validation
    segments; returns the :class:`~nnbc.identify.results.IdentResult`."""
    opts = opts or Options()
    par, th = fit.par, fit.theta
    num, den = par.lin(th)
    model = par.model(th, ts, name=name)
    segs, y_all, yh_all = [], [], []
    scale = float(np.std(np.concatenate([r.y for r in est]))) or 1.0
    full_sim, full_x, val_x = {}, {}, []
    diverged = False
    for e, (r, rf) in enumerate(zip(est, full, strict=True)):
        zi = par.zi(th, e)
        sim = Simulator(par, [rf.u])
        yh = sim.run(th, zis=[zi])
        full_sim[e] = yh
        full_x[e] = sim.x
        segs.append(SegmentResult("estimation", r.source, 0, r.u, r.y, yh[: r.n],
                                  "estimated" if par.nz else "zero"))
    val_results = []
    nw = int(opts.init_window)
    for sgm in val:
        rec = sgm.record
        first = sgm.start
        if nw:
            # the benchmarks' convention: the state from the first nw samples of the
            # segment (model fixed), those samples left out of the metrics
            if rec.n - sgm.start <= nw:
                raise InputError(f"{rec.source}: {rec.n - sgm.start} validation samples, "
                                 f"not more than the init window", source="--init-window")
            z0 = np.zeros(par.st.n_state)
            if sgm.est_index is not None:
                # the state the estimation samples reach, as a start for the estimate
                z0 = _state_at(par, th, full[sgm.est_index].u, par.zi(th, sgm.est_index),
                               sgm.start)
            uu, yy = rec.u[sgm.start:], rec.y[sgm.start:]
            z = _estimate_state(par, th, uu[:nw], yy[:nw], z0, scale)
            sim = Simulator(par, [uu])
            yh = sim.run(th, zis=[z])[nw:]
            val_x.append(sim.x[nw:])
            first = sgm.start + nw
            how = (f"estimated from its first {nw} samples (--init-window {nw}; those "
                   f"samples are not scored)")
        elif sgm.est_index is not None:
            yh = full_sim[sgm.est_index][sgm.start:]
            val_x.append(full_x[sgm.est_index][sgm.start:])
            how = "continued from the estimation samples"
        else:
            if opts.val_state == "zero":
                z = np.zeros(par.st.n_state)
                how = "zero"
            else:
                w0 = float(par.w(th, rec.u[:1])[0])
                z = steady_state(num, den, w0)
                if par.st.integrator:
                    how = "zero (the model integrates: no steady state)"
                else:
                    how = "steady state for the first input sample"
                if opts.val_state == "estimate":
                    z = _estimate_state(par, th, rec.u, rec.y, z, scale)
                    how = "estimated from the validation output (--validation-state estimate)"
            sim = Simulator(par, [rec.u])
            yh = sim.run(th, zis=[z])
            val_x.append(sim.x)
        val_results.append(SegmentResult("validation", rec.source, first,
                                         rec.u[first:], rec.y[first:], yh, how))
    for s in segs + val_results:
        ref = np.max(np.abs(s.y - s.y.mean())) if s.y.size else 0.0
        if (not np.all(np.isfinite(s.yhat))) or (
                np.max(np.abs(s.yhat - s.y.mean())) > 100 * max(ref, 1e-300)):
            diverged = True
    warnings = list(fit.warnings) + range_warnings(par, th, val_results, val_x)
    if par.out_kind == "saturation":
        lo, hi = par.rails(th)
        yh_est = np.concatenate([s.yhat for s in segs])
        tol = 1e-9 * (hi - lo)
        if float(np.min(yh_est)) > lo + tol and float(np.max(yh_est)) < hi - tol:
            warnings.append(f"output saturation inactive: rails [{lo:.6g}, {hi:.6g}] are "
                            f"never reached by the simulated output")
    converged = fit.stable and fit.status > 0 and not diverged
    msg = fit.message
    if diverged:
        why = "the simulated output diverges on the validation data"
        if opts.strict:
            raise IdentificationError(f"{par.st.label()}: {why}; try other --orders, "
                                      f"more data or another structure")
        warnings.append(why)
        msg = why
    for s in segs:
        y_all.append(s.y)
        yh_all.append(s.yhat)
    ye, yhe = np.concatenate(y_all), np.concatenate(yh_all)
    if val_results:
        yv = np.concatenate([s.y for s in val_results])
        yhv = np.concatenate([s.yhat for s in val_results])
        fit_val, rms_val = fit_percent(yv, yhv), rms(yv - yhv)
    else:
        fit_val = rms_val = math.nan
    offsets = {"input_offset": par.u0(th) if par.has_u0 else None,
               "output_offset": (par.y0(th) if par.has_y0 or par.out_kind == "poly"
                                 else None),
               "input_offset_estimated": bool(par.has_u0),
               "output_offset_estimated": bool(par.has_y0 or par.out_kind == "poly"),
               "note": _offset_note(par)}
    states = [(r.source, par.zi(th, e)) for e, r in enumerate(est)]
    one = len(full) == 1 and len(val_results) <= 1 and (
        not val_results or val[0].est_index == 0)
    return IdentResult(
        model=model, structure=par.st, n_est=int(ye.size), fit_est=fit_percent(ye, yhe),
        fit_val=fit_val, rms_est=rms(ye - yhe), rms_val=rms_val, converged=converged,
        status=fit.status, message=msg, nfev=fit.nfev, max_pole=fit.max_pole,
        starts=fit.starts, yhat=full_sim[0] if one else None,
        y=full[0].y if one else None, u=full[0].u if one else None,
        elapsed=fit.elapsed, segments=segs + val_results, offsets=offsets,
        initial_states=states, warnings=warnings, cost=fit.cost, n_params=par.n,
        edges=par.edges(th), rails=par.rails(th), theta=th)


def _offset_note(par: Param) -> str:
    parts = []
    if par.in_kind in ("deadzone", "saturation"):
        parts.append("input offset held by the dead-zone/saturation edges")
    elif not par.has_u0:
        parts.append("no input offset (redundant with the output offset for this "
                     "structure)" if par.in_kind != "pwl" else "no input offset (pwl input)")
    if par.out_kind == "pwl":
        parts.append("output offset held by the pwl values")
    return "; ".join(parts)


def identify_records(records: list, ts: float, structure: Structure, split=None,
                     validation: list | None = None, opts: Options | None = None,
                     name: str = "identified") -> IdentResult:
    """Fit ``structure`` to the estimation part of ``records`` and score it on the
    validation part (see :func:`nnbc.identify.data.plan`)."""
    opts = opts or Options()
    est, full, val = plan(records, split, validation)
    if not (math.isfinite(ts) and ts > 0):
        raise InputError(f"sample time must be positive, got {ts}", source="--ts")
    fit = fit_structure(est, structure, opts)
    why = _unusable(fit, opts)
    if why and opts.strict:
        raise IdentificationError(f"{structure.label()}: {why}"
                                  + ("" if fit.budget_hit else
                                     "; try other --orders, more data or another structure"))
    res = evaluate(fit, est, full, val, ts, opts, name=name)
    if why:
        res.message = why
    return res


def identify(u, y, ts: float, orders=(2, 3, 3), input_nl: str = "deadzone",
             output_nl: str = "poly2", split=0.5, n_starts: int = 4, seed: int = 0,
             integrator: bool = False, max_nfev: int = 400, probe_nfev: int = 30,
             n_refine: int = 2, pole_tol: float = 1e-4, strict: bool = True,
             offsets: bool = True, init_state: bool | None = None, validate=None,
             val_state: str = "steady", init_window: int = 0,
             name: str = "identified") -> IdentResult:
    """Fit a Hammerstein-Wiener model by minimising the simulation error.

    Parameters
    ----------
    u, y : array_like
        Input and measured output, same length (one experiment).
    ts : float
        Sample time [s] (stored in the model; the fit itself works in samples).
    orders : (nb, nf, nk)
        Numerator length, denominator order and input delay of the linear block.
    input_nl, output_nl : str
        ``"deadzone"``, ``"saturation"``, ``"pwlN"``, ``"polyN"``, ``"none"`` /
        ``"polyN"``, ``"pwlN"``, ``"saturation"``, ``"none"``.
    split : float or int
        Estimation length: a fraction in (0, 1] or a number of samples (from the
        start); the rest validates, continuing the same experiment.  ``1`` uses every
        sample for estimation.
    n_starts : int
        Number of starts (initial dead-zone edges, or linear initialisations).
    seed : int
        Seeds the random starts (same seed, same fit).
    max_nfev, probe_nfev, n_refine : int
        Every start is first run for ``probe_nfev`` evaluations; the ``n_refine`` best
        are then continued for up to ``max_nfev`` more.
    integrator : bool
        Constrain ``F(q) = (1 - q^-1) F'(q)`` (an exact pole at z = 1).
    pole_tol : float
        A fit with a pole (other than the declared integrator) of modulus above
        ``1 - pole_tol`` is unstable: the poles must lie strictly inside the unit circle.
    strict : bool
        Raise :class:`IdentificationError` when the best start is unstable, diverges
        or stopped on its evaluation budget; otherwise return it with ``converged =
        False`` and a warning.
    offsets : bool
        Estimate input/output offsets (where not redundant; an input offset always
        with an integrator).
    init_state : bool, optional
        Estimate the initial state (default: yes, except with ``integrator``: the
        integrator's constant free response and the output map's offset/curvature are
        then not separately identifiable, so a record starting at rest is fitted from
        zero state).
    validate : (u, y), optional
        A separate validation experiment (then ``split`` defaults to all samples).
    val_state : {"steady", "zero", "estimate"}
        Initial state of a separate validation experiment.
    init_window : int
        Estimate each validation segment's initial state from its first
        ``init_window`` samples only (the model fixed) and leave them out of the
        validation metrics (0: off).
    name : str
        The identified model's name.

    Returns
    -------
    IdentResult
    """
    nb, nf, nk = (int(v) for v in orders)
    st = Structure(nb, nf, nk, input_nl, output_nl, bool(integrator))
    u = np.ascontiguousarray(u, dtype=np.float64).reshape(-1)
    y = np.ascontiguousarray(y, dtype=np.float64).reshape(-1)
    _check_arrays(u, y, "data")
    recs = [Record(u, y, "data")]
    vals = None
    if validate is not None:
        vu = np.ascontiguousarray(validate[0], dtype=np.float64).reshape(-1)
        vy = np.ascontiguousarray(validate[1], dtype=np.float64).reshape(-1)
        _check_arrays(vu, vy, "validation")
        vals = [Record(vu, vy, "validation")]
        split = 1.0 if split == 0.5 else split
    opts = Options(n_starts=n_starts, seed=seed, max_nfev=max_nfev, probe_nfev=probe_nfev,
                   n_refine=n_refine, pole_tol=pole_tol, strict=strict, offsets=offsets,
                   init_state=None if init_state is None else bool(init_state),
                   val_state=val_state, init_window=int(init_window))
    t0 = time.perf_counter()
    res = identify_records(recs, ts, st, split, vals, opts, name=name)
    res.elapsed = time.perf_counter() - t0
    return res


def _check_arrays(u, y, src):
    if u.size != y.size:
        raise InputError(f"input has {u.size} samples but output has {y.size}", source=src)
    for nm, v in (("input", u), ("output", y)):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise InputError(f"non-finite value at sample {int(bad[0])}", source=src, key=nm)
        if v.size and np.ptp(v) == 0:
            raise InputError("constant signal", source=src, key=nm)


__all__ = ["IdentificationError", "Options", "Fit", "fit_structure", "evaluate",
           "identify_records", "identify", "max_pole"]
