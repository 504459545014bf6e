"""Structure search on the estimation data only.

Two stages, every fit in parallel on local cores (:mod:`nnbc.parallel`):

1. linear output-error models (``none / OE(nb, nf, nk) / poly1``, i.e. with an output
   offset) over the grid of orders and delays, each with and without an integrator; the
   ``keep`` best by the criterion give the candidate linear blocks;
2. every input nonlinearity x output nonlinearity with each kept linear block.

The default criterion (``"holdout"``) is the simulation error on estimation data the
fit did not use: with one estimation record every candidate is fitted on its head and
simulated on, continuing, over its held-back tail (``holdout``, default the last
quarter); with several records, leave one record out (each record in turn is simulated
by the model fitted on the others, from a state estimated on its first samples, which
are not scored).  The linear candidates are in the same pool, so the chosen structure
is never worse on the held-back data than the best linear one.  Akaike's
(``AIC = N ln(V) + 2 p``) and the Bayesian (``BIC = N ln(V) + p ln(N)``) criteria of the
estimation fit remain as options.  The validation data are not seen here: the caller
refits the chosen structure on all estimation data (:func:`refit_and_check`) and
scores it on them once.  See ``docs/identification.md``.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass, field

import numpy as np

from nnbc.errors import InputError
from nnbc.identify.data import Record
from nnbc.identify.estimate import (
    Fit,
    IdentificationError,
    Options,
    _estimate_state,
    fit_structure,
)
from nnbc.identify.results import fit_percent
from nnbc.identify.structures import Simulator, Structure, parse_nl, steady_state

DEFAULT_INPUTS = ("none", "deadzone", "saturation", "poly3", "poly5", "pwl5")
DEFAULT_OUTPUTS = ("poly1", "poly3", "pwl5", "saturation")
DEFAULT_NB = (1, 2, 3)
DEFAULT_NF = (1, 2, 3)
DEFAULT_NK = (0, 1, 2)
CRITERIA = ("blocks", "holdout", "aic", "bic")
#: Default held-back fraction of a single estimation record.
HOLDOUT = 0.25
#: Contiguous blocks of a single estimation record (``"blocks"``): each held back in turn.
BLOCKS = 4
#: Candidate fits score about this many samples (every ``stride``-th of a longer record;
#: the simulation runs at the full rate) and stop after :data:`SEARCH_NFEV` evaluations:
#: a ranking, not the final model, which is refitted with every sample and the full
#: ``--max-nfev`` (:func:`refit_and_check`).
SEARCH_ROWS = 5000
SEARCH_NFEV = 150


@dataclass
class Candidate:
    """One structure tried by the search."""

    structure: Structure
    stage: int
    criterion: float = math.inf
    fit_est: float = math.nan
    n_params: int = 0
    cost: float = math.inf
    status: int = -99
    error: str = ""
    elapsed: float = 0.0
    #: RMS and fit % of the simulation on the held-back data (``"holdout"``)
    heldback_rms: float = math.nan
    heldback_fit: float = math.nan
    #: mean squared simulation error of every fold (``"blocks"``: one per held-back
    #: block, or per left-out record)
    fold_mse: list = field(default_factory=list)
    #: inside the one-standard-error band of the best (``"blocks"``)
    within_1se: bool = False

    def as_dict(self) -> dict:
        def num(v):
            return float(v) if math.isfinite(v) else None

        return {"structure": self.structure.label(), "stage": self.stage,
                "integrator": self.structure.integrator,
                "criterion": num(self.criterion), "estimation_fit_percent": num(self.fit_est),
                "heldback_rms": num(self.heldback_rms),
                "heldback_fit_percent": num(self.heldback_fit),
                "n_parameters": self.n_params, "cost": num(self.cost),
                "status": self.status, "error": self.error,
                "elapsed_s": round(self.elapsed, 3),
                "fold_mse": [num(v) for v in self.fold_mse],
                "within_1se": self.within_1se}

    @classmethod
    def from_dict(cls, d: dict) -> "Candidate":
        """A candidate written by :meth:`as_dict` (``--resume``)."""
        st = structure_from_label(d["structure"])

        def num(v):
            return math.inf if v is None else float(v)

        return cls(st, int(d["stage"]), criterion=num(d["criterion"]),
                   fit_est=math.nan if d["estimation_fit_percent"] is None
                   else float(d["estimation_fit_percent"]),
                   n_params=int(d["n_parameters"]), cost=num(d.get("cost")),
                   status=int(d["status"]), error=str(d["error"]),
                   elapsed=float(d["elapsed_s"]),
                   heldback_rms=math.nan if d["heldback_rms"] is None
                   else float(d["heldback_rms"]),
                   heldback_fit=math.nan if d["heldback_fit_percent"] is None
                   else float(d["heldback_fit_percent"]),
                   fold_mse=[math.inf if v is None else float(v)
                             for v in d.get("fold_mse", [])])


def structure_from_label(label: str) -> Structure:
    """Inverse of :meth:`Structure.label` (``"poly3/oe(2,3,1)/pwl5+int"``)."""
    integ = label.endswith("+int")
    core = label[:-4] if integ else label
    i_nl, lin, o_nl = core.split("/")
    nb, nf, nk = (int(v) for v in lin[3:-1].split(","))
    return Structure(nb, nf, nk, i_nl, o_nl, integ)


@dataclass
class SearchResult:
    """Ranking (best first).  ``interrupted``: the search stopped early (Ctrl-C); the
    ranking holds the candidates finished by then."""

    criterion: str
    ranking: list
    best: Fit | None = None
    warnings: list = field(default_factory=list)
    elapsed: float = 0.0
    interrupted: bool = False
    holdout: str = ""
    holdout_fraction: float = HOLDOUT
    blocks: int = BLOCKS
    #: candidates refused after the refit, with the reason (:func:`refit_and_check`)
    rejected: list = field(default_factory=list)


def criterion_value(kind: str, n: int, sse: float, p: int) -> float:
    """``N ln(SSE/N) + 2p`` (AIC) or ``N ln(SSE/N) + p ln N`` (BIC)."""
    if not (math.isfinite(sse) and sse > 0):
        return -math.inf if sse == 0 else math.inf
    base = n * math.log(sse / n)
    return base + (2.0 * p if kind == "aic" else p * math.log(n))


def folds(est: list, holdout: float, init_window: int = 0, blocks: int = 0) -> list:
    """The (fit records, held-back records) pairs of the held-back criteria.  Several
    records: leave one out.  One record: with ``blocks`` (``"blocks"``), ``blocks``
    contiguous blocks of equal length, each held back in turn (the fit on the pieces
    before and after it, as separate records; the block simulated from a state estimated
    on its first samples); else its head and tail (``holdout`` of it)."""
    if len(est) == 1 and blocks:
        r = est[0]
        edges = [int(round(i * r.n / blocks)) for i in range(blocks + 1)]
        if r.n // blocks < 20:
            raise InputError(f"{r.source}: {r.n} estimation samples are too few for "
                             f"{blocks} held-back blocks", source="--blocks")
        out = []
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            fit_recs = [Record(r.u[i:j], r.y[i:j], r.source)
                        for i, j in ((0, a), (b, r.n)) if j - i > 0]
            out.append((fit_recs, [(Record(r.u[a:b], r.y[a:b], r.source), 0, None)]))
        return out
    if len(est) == 1:
        r = est[0]
        m = int(round((1.0 - holdout) * r.n))
        if m < 2 or r.n - m < 2:
            raise InputError(f"{r.source}: {r.n} estimation samples leave no held-back "
                             f"tail of {holdout:g}", source="--holdout")
        return [([Record(r.u[:m], r.y[:m], r.source)], [(r, m, 0)])]
    out = []
    for i, r in enumerate(est):
        others = [q for j, q in enumerate(est) if j != i]
        out.append((others, [(r, 0, None)]))
    return out


def _score_fold(fit: Fit, held: list, opts: Options) -> tuple[float, int, list, list]:
    """(sum of squared errors, samples, measured, simulated) of ``fit`` on the held-back
    parts: a tail continues the fitted record's state; a left-out record starts from a
    state estimated on its first samples (``init_window``, else ``2 n_state + 10``)
    which are not scored."""
    par, th = fit.par, fit.theta
    sse, n, ys, yhs = 0.0, 0, [], []
    scale = float(np.std(np.concatenate([r.y for r, _, _ in held]))) or 1.0
    for rec, start, e in held:
        if e is not None:
            yh = Simulator(par, [rec.u]).run(th, zis=[par.zi(th, e)])[start:]
            y = rec.y[start:]
        else:
            nw = int(opts.init_window) or (2 * par.st.n_state + 10)
            nw = min(nw, rec.n // 2)
            num, den = par.lin(th)
            z0 = steady_state(num, den, float(par.w(th, rec.u[:1])[0]))
            z = _estimate_state(par, th, rec.u[:nw], rec.y[:nw], z0, scale)
            yh = Simulator(par, [rec.u]).run(th, zis=[z])[nw:]
            y = rec.y[nw:]
        with np.errstate(all="ignore"):
            e2 = float(np.sum((y - yh) ** 2))
        if not math.isfinite(e2):
            e2 = math.inf
        sse += e2
        n += y.size
        ys.append(y)
        yhs.append(yh)
    return sse, n, ys, yhs


def _task(item):
    """Worker: fit and score one structure (estimation records from the pool state).
    Returns a :class:`Candidate`."""
    from nnbc.parallel import get_state

    st, stage = item
    est, opts = get_state("ident_est"), get_state("ident_opts")
    crit, holdout = get_state("ident_criterion"), get_state("ident_holdout")
    blocks = get_state("ident_blocks", BLOCKS)
    t0 = time.perf_counter()
    c = Candidate(st, stage)
    try:
        if crit in ("holdout", "blocks"):
            sse, n, ys, yhs, fits = 0.0, 0, [], [], []
            for fit_recs, held in folds(est, holdout, opts.init_window,
                                        blocks if crit == "blocks" else 0):
                fit = fit_structure(fit_recs, st, opts)
                fits.append(fit)
                if not fit.stable:
                    raise IdentificationError(f"unstable (pole modulus {fit.free_pole:.6g})")
                s, k, y, yh = _score_fold(fit, held, opts)
                sse, n = sse + s, n + k
                c.fold_mse.append(s / k if math.isfinite(s) else math.inf)
                ys += y
                yhs += yh
            c.cost = float(np.mean([f.cost for f in fits]))
            c.status = min(f.status for f in fits)
            c.fit_est = float(np.mean([f.fit_est for f in fits]))
            c.n_params = fits[0].par.n
            y_all, yh_all = np.concatenate(ys), np.concatenate(yhs)
            if math.isfinite(sse) and np.all(np.isfinite(yh_all)):
                c.heldback_rms = math.sqrt(sse / n)
                c.heldback_fit = fit_percent(y_all, yh_all)
                c.criterion = float(np.mean(c.fold_mse)) if crit == "blocks" else sse / n
            else:
                c.error = "diverges on the held-back data"
        else:
            fit = fit_structure(est, st, opts)
            n = int(sum(r.n for r in est))
            sse = 2.0 * fit.cost * (float(np.std(np.concatenate([r.y for r in est]))) ** 2
                                    or 1.0)
            c.cost, c.status, c.fit_est, c.n_params = fit.cost, fit.status, fit.fit_est, \
                fit.par.n
            if fit.stable:
                c.criterion = criterion_value(crit, n, sse, fit.par.n)
            else:
                c.error = f"unstable (pole modulus {fit.free_pole:.6g})"
    except ValueError as exc:
        c.error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        c.criterion = math.inf
    c.elapsed = time.perf_counter() - t0
    return c


def _init(est, opts, criterion, holdout, blocks=BLOCKS):
    from nnbc.parallel import set_state

    set_state(ident_est=est, ident_opts=opts, ident_criterion=criterion,
              ident_holdout=holdout, ident_blocks=blocks)


def heldback_range_warnings(fold_list: list, rel: float = 0.05) -> list:
    """A warning for every fold whose held-back input leaves the input range of its fitted
    records by more than ``rel`` of that range: such a fold scores how a candidate
    extrapolates, which the final model, fitted on all estimation data, may not need."""
    out = []
    for i, (fit_recs, held) in enumerate(fold_list):
        u_fit = np.concatenate([r.u for r in fit_recs])
        lo, hi = float(np.min(u_fit)), float(np.max(u_fit))
        width = hi - lo
        u_held = np.concatenate([r.u[start:] for r, start, _ in held])
        below, above = lo - float(np.min(u_held)), float(np.max(u_held)) - hi
        worst = max(below, above)
        if width > 0 and worst > rel * width:
            what = "the held-back tail" if len(fold_list) == 1 else f"held-back fold {i + 1}"
            out.append(f"the input of {what} leaves the range of the data fitted for it "
                       f"[{lo:.6g}, {hi:.6g}] by {max(below, 0):.4g} below and "
                       f"{max(above, 0):.4g} above ({100 * worst / width:.1f} % of the "
                       f"range): its score rewards extrapolation")
    return out


def one_se_order(cands: list) -> list:
    """The one-standard-error rule (Hastie, Tibshirani and Friedman, *The Elements of
    Statistical Learning*, 2nd ed., sec. 7.10), on paired fold errors: a candidate is
    within one standard error of the best (lowest mean fold error) when its mean exceeds
    the best one's by at most the standard error of their fold-wise differences
    (``std(e_c - e_best, ddof=1) / sqrt(K)``: every candidate is scored on the same
    folds, so what all candidates share, a block that is hard for every model, cancels).
    The band is ordered by the number of parameters (ties: the lower mean error), then
    come the other candidates by their mean error.  Marks ``within_1se``.  Without at
    least two finite fold errors of the best, the plain order."""
    ok = sorted((c for c in cands if math.isfinite(c.criterion)),
                key=lambda c: (c.criterion, c.structure.label()))
    rest = sorted((c for c in cands if not math.isfinite(c.criterion)),
                  key=lambda c: c.structure.label())
    for c in cands:
        c.within_1se = False
    if not ok:
        return rest
    best = ok[0]
    f = np.asarray(best.fold_mse, dtype=float)
    if f.size < 2 or not np.all(np.isfinite(f)):
        return ok + rest
    band = []
    for c in ok:
        g = np.asarray(c.fold_mse, dtype=float)
        if c is best or (g.shape == f.shape and c.criterion - best.criterion
                         <= float(np.std(g - f, ddof=1)) / math.sqrt(f.size)):
            band.append(c)
    for c in band:
        c.within_1se = True
    band.sort(key=lambda c: (c.n_params, c.criterion, c.structure.label()))
    return band + [c for c in ok if not c.within_1se] + rest


def grid(inputs=DEFAULT_INPUTS, outputs=DEFAULT_OUTPUTS, nb=DEFAULT_NB, nf=DEFAULT_NF,
         nk=DEFAULT_NK, integrator: bool | None = None) -> tuple[list, list, list]:
    """Validated search grid: (linear structures of stage 1, inputs, outputs).  The
    linear structures come with and without an integrator (``integrator=None``), or
    only one kind."""
    for s in inputs:
        parse_nl(s, "input")
    for s in outputs:
        parse_nl(s, "output")
    if not (inputs and outputs and nb and nf and nk):
        raise InputError("empty search grid", source="--search")
    kinds = (False, True) if integrator is None else (bool(integrator),)
    lin = [Structure(b, f, k, "none", "poly1", i)
           for i in kinds for b in sorted(set(nb)) for f in sorted(set(nf))
           for k in sorted(set(nk)) if f >= 1 or not i]
    return lin, list(inputs), list(outputs)


def fingerprint(est: list, opts: Options, criterion: str, holdout: float, grid_args) -> str:
    """A digest of everything a search's ranking depends on (``--resume`` refuses a
    folder searched with other data or settings)."""
    h = hashlib.sha256()
    for r in est:
        h.update(np.ascontiguousarray(r.u).tobytes())
        h.update(np.ascontiguousarray(r.y).tobytes())
    h.update(json.dumps([repr(sorted(opts.__dict__.items())), criterion, holdout,
                         repr(grid_args)]).encode())
    return h.hexdigest()[:16]


def search(est: list, opts: Options | None = None, inputs=DEFAULT_INPUTS,
           outputs=DEFAULT_OUTPUTS, nb=DEFAULT_NB, nf=DEFAULT_NF, nk=DEFAULT_NK,
           integrator: bool | None = None, criterion: str = "holdout", keep: int = 3,
           workers: int = 1, progress: bool = True, holdout: float = HOLDOUT,
           done: dict | None = None, on_candidate=None, blocks: int = BLOCKS) -> SearchResult:
    """Search input nonlinearity x orders x delay x output nonlinearity on the
    estimation records ``est`` only.

    Parameters
    ----------
    est : list of Record
        Estimation experiments.
    opts : Options
        Fit settings for every candidate (a candidate that stops on its budget is kept,
        with its status, whatever ``opts.strict``).
    inputs, outputs : sequence of str
        Input and output nonlinearities tried in stage 2.
    nb, nf, nk : sequence of int
        Orders and delays tried in stage 1.
    integrator : bool, optional
        ``None`` (default): the linear stage tries every block with and without an
        integrator; ``True``/``False``: only with / only without.
    criterion : {"blocks", "holdout", "aic", "bic"}
        ``"blocks"``: the mean simulation error over held-back contiguous blocks (one
        record: ``blocks`` of them; several: each record), the simplest structure
        within one standard error of the best first (:func:`one_se_order`);
        ``"holdout"``: the simulation error on the held-back tail (several records:
        leave one out); or an information criterion of the estimation fit.
    keep : int
        Linear blocks of stage 1 carried to stage 2.
    workers : int
        Processes (``nnbc.parallel``).
    progress : bool
        Progress lines on stderr (:mod:`nnbc.progress`).
    holdout : float
        Held-back fraction of a single estimation record (``"holdout"``).
    done : dict, optional
        ``label -> Candidate`` already finished (``--resume``): not fitted again.
    on_candidate : callable, optional
        Called with each finished :class:`Candidate`.
    blocks : int
        Held-back blocks of a single estimation record (``"blocks"``).

    Returns
    -------
    SearchResult
        On Ctrl-C (SIGINT, or SIGTERM while the search runs) the candidates finished so
        far, with ``interrupted=True``.
    """
    import signal

    from nnbc.parallel import Pool
    from nnbc.progress import Progress

    opts = opts or Options()
    if criterion not in CRITERIA:
        raise InputError(f"expected one of {', '.join(CRITERIA)}, got {criterion!r}",
                         source="--criterion")
    if keep < 1:
        raise InputError(f"must be at least 1, got {keep}", source="--search-keep")
    if not 0.0 < holdout < 1.0:
        raise InputError(f"must be a fraction in (0, 1), got {holdout}", source="--holdout")
    if blocks < 2:
        raise InputError(f"must be at least 2, got {blocks}", source="--blocks")
    t0 = time.perf_counter()
    lin, ins, outs = grid(inputs, outputs, nb, nf, nk, integrator)
    nblk = blocks if criterion == "blocks" else 0
    if criterion in ("holdout", "blocks"):
        n_fit = max(sum(len(r.u) for r in recs)  # also refuses a too short record now
                    for recs, _ in folds(est, holdout, opts.init_window, nblk))
    else:
        n_fit = sum(r.n for r in est)
    stride = opts.stride if opts.stride > 1 else max(1, n_fit // SEARCH_ROWS)
    fopts = Options(**{**opts.__dict__, "strict": False, "stride": stride,
                       "max_nfev": min(opts.max_nfev, SEARCH_NFEV)})
    cands: dict[Structure, Candidate] = {}
    done = dict(done or {})
    interrupted = False

    def run(items, desc, pool):
        todo = []
        for st, stage in items:
            if st.label() in done:
                cands[st] = done[st.label()]
            else:
                todo.append((st, stage))
        bar = Progress(len(todo), desc, enabled=progress and bool(todo), runs=len(todo))
        try:
            for _, c in pool.imap(_task, todo):
                cands[c.structure] = c
                if on_candidate is not None:
                    on_candidate(c)
                bar.advance(1, what=c.structure.label())
        finally:
            bar.done()

    def on_term(signum, frame):
        raise KeyboardInterrupt

    try:
        old_term = signal.signal(signal.SIGTERM, on_term)
    except ValueError:  # not the main thread
        old_term = None
    try:
        with Pool(workers, _init, (est, fopts, criterion, holdout, blocks)) as pool:
            run([(s, 1) for s in lin], "search: linear blocks", pool)
            ok = sorted((c for c in cands.values() if math.isfinite(c.criterion)),
                        key=lambda c: c.criterion)
            if not ok:
                raise InputError("no linear structure of the search grid could be fitted "
                                 "(all unstable or too few samples)", source="--search")
            kept = [c.structure for c in ok[:keep]]
            stage2 = []
            for ls in kept:
                for i in ins:
                    for o in outs:
                        st = Structure(ls.nb, ls.nf, ls.nk, i, o, ls.integrator)
                        if st not in cands and (st, 2) not in stage2:
                            stage2.append((st, 2))
            run(stage2, "search: nonlinear structures", pool)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    if criterion == "blocks":
        ranking = one_se_order(list(cands.values()))
    else:
        ranking = sorted(cands.values(), key=lambda c: (c.criterion, c.structure.label()))
    warnings = _nested_warnings(cands)
    if criterion in ("holdout", "blocks"):
        warnings += heldback_range_warnings(folds(est, holdout, opts.init_window, nblk))
    ho = ""
    if len(est) > 1 and criterion in ("holdout", "blocks"):
        ho = f"leave one of the {len(est)} estimation records out"
    elif criterion == "holdout":
        ho = (f"the last {holdout:g} of {est[0].source} held back (the fit on the first "
              f"{1 - holdout:g})")
    elif criterion == "blocks":
        ho = (f"{blocks} contiguous blocks of {est[0].source}, each held back in turn (the "
              f"fit on the others)")
    if criterion == "blocks" and ho:
        ho += "; the simplest structure within one standard error of the best"
    return SearchResult(criterion=criterion, ranking=ranking, warnings=warnings,
                        elapsed=time.perf_counter() - t0, interrupted=interrupted,
                        holdout=ho, holdout_fraction=holdout, blocks=blocks)


def refit_and_check(result: SearchResult, est: list, full: list, val: list, ts: float,
                    opts: Options, name: str = "identified", tries: int = 10):
    """Refit the best-ranked structures on all estimation data, in ranking order, and
    keep the first whose fit is stable, converged (or ``opts.strict`` off) and whose
    simulation stays finite and bounded on every segment; the refused ones are listed
    in ``result.rejected``.  Returns ``(fit, IdentResult)``.

    Raises
    ------
    IdentificationError
        None of the first ``tries`` finite candidates passes.
    """
    from nnbc.identify.estimate import _unusable, evaluate

    strict_opts = Options(**{**opts.__dict__, "strict": True})
    tried = 0
    for c in result.ranking:
        if not math.isfinite(c.criterion):
            break
        if tried >= tries:
            break
        tried += 1
        try:
            fit = fit_structure(est, c.structure, opts)
            why = _unusable(fit, opts)
            if why and (opts.strict or not fit.stable):
                raise IdentificationError(why)
            res = evaluate(fit, est, full, val, ts, strict_opts, name=name)
        except ValueError as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            result.rejected.append((c.structure.label(), msg))
            continue
        result.best = fit
        return fit, res
    raise IdentificationError(
        f"none of the {tried} best-ranked structures passes after its refit on all "
        f"estimation data (" + "; ".join(f"{s}: {m}" for s, m in result.rejected[:3])
        + "); the ranking is in search.csv")


def search_csv(result: SearchResult) -> str:
    """``search.csv``: every candidate, best first."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["rank", "structure", "stage", "integrator", "n_parameters",
                "estimation_fit_percent", "heldback_rms", "heldback_fit_percent",
                "criterion_" + result.criterion, "fold_mse", "within_1se", "status", "error",
                "elapsed_s"])

    def f(v):
        return "" if v is None or not math.isfinite(v) else repr(float(v))

    for i, c in enumerate(result.ranking, 1):
        status = "failed" if c.error else ("budget" if c.status == 0 else "converged")
        w.writerow([i, c.structure.label(), c.stage, int(c.structure.integrator), c.n_params,
                    f(c.fit_est), f(c.heldback_rms), f(c.heldback_fit), f(c.criterion),
                    ";".join(f"{v:.6g}" for v in c.fold_mse), int(c.within_1se),
                    status, c.error, f"{c.elapsed:.3f}"])
    return buf.getvalue()


def _nested_warnings(cands: dict, rel: float = 1e-3, limit: int = 5) -> list:
    """"A bigger structure fits worse than a nested smaller one": the bigger one's
    optimiser ended in a worse local minimum (its cost can only be lower or equal at
    the global minimum)."""
    bad = []
    items = [c for c in cands.values() if math.isfinite(c.cost)]
    for small in items:
        for big in items:
            if small.structure.nested_in(big.structure) and \
                    big.cost > small.cost * (1 + rel) + 1e-300:
                bad.append((big.cost / small.cost, big, small))
    bad.sort(key=lambda t: -t[0])
    out = [f"{b.structure.label()} fits worse than the nested {s.structure.label()} "
           f"(estimation fit {b.fit_est:.2f} % < {s.fit_est:.2f} %): a local minimum"
           for _, b, s in bad[:limit]]
    if len(bad) > limit:
        out.append(f"... and {len(bad) - limit} more nested pairs where the bigger "
                   f"structure fits worse")
    return out


def ranking_table(result: SearchResult, top: int = 20) -> str:
    """Markdown table of the ``top`` candidates."""
    crit = {"holdout": "held-back MSE", "blocks": "mean held-back MSE"}.get(
        result.criterion, result.criterion.upper())
    lines = [f"| rank | structure | {crit} | held-back fit % | est. fit % | parameters |"
             " status |", "|---|---|---|---|---|---|---|"]
    for i, c in enumerate(result.ranking[:top], 1):
        cr = f"{c.criterion:.6g}" if math.isfinite(c.criterion) else "-"
        hb = f"{c.heldback_fit:.2f}" if math.isfinite(c.heldback_fit) else "-"
        fe = f"{c.fit_est:.2f}" if math.isfinite(c.fit_est) else "-"
        status = c.error or ("budget" if c.status == 0 else "converged")
        lines.append(f"| {i} | {c.structure.label()} | {cr} | {hb} | {fe} | {c.n_params} | "
                     f"{status.replace('|', '/')} |")
    return "\n".join(lines) + "\n"
