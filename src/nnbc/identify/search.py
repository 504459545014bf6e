"""Structure search on the estimation data only.

Two stages, every fit in parallel on local cores (:mod:`nnbc.parallel`):

1. linear output-error models (``none / OE(nb, nf, nk) / poly1``, i.e. with an output
   offset) over the grid of orders and delays; the ``keep`` best by the criterion
   give the candidate linear blocks;
2. every input nonlinearity x output nonlinearity with each kept linear block.

The criterion is Akaike's information criterion of the simulation error on the
estimation data, ``AIC = N ln(V) + 2 p`` (``V`` the mean squared simulation error, ``p``
every estimated parameter, initial states included), or the Bayesian one
``BIC = N ln(V) + p ln(N)``.  The validation data are not seen here: the caller scores
the chosen model on them once, at the end.  See ``docs/identification.md``.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from nnbc.errors import InputError
from nnbc.identify.estimate import Fit, Options, fit_structure
from nnbc.identify.structures import Structure, parse_nl

DEFAULT_INPUTS = ("none", "deadzone", "saturation", "poly3", "poly5", "pwl5")
DEFAULT_OUTPUTS = ("poly1", "poly3", "pwl5", "saturation")
DEFAULT_NB = (1, 2, 3)
DEFAULT_NF = (1, 2, 3)
DEFAULT_NK = (0, 1, 2)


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

    def as_dict(self) -> dict:
        def num(v):
            return float(v) if math.isfinite(v) else None

        return {"structure": self.structure.label(), "stage": self.stage,
                "criterion": num(self.criterion), "estimation_fit_percent": num(self.fit_est),
                "n_parameters": self.n_params, "status": self.status, "error": self.error,
                "elapsed_s": round(self.elapsed, 3)}


@dataclass
class SearchResult:
    """Ranking (best first) and the chosen structure's fit on all estimation data."""

    criterion: str
    ranking: list
    best: Fit
    warnings: list = field(default_factory=list)
    elapsed: float = 0.0


def criterion_value(kind: str, n: int, sse: float, p: int) -> float:
    """``N ln(SSE/N) + 2p`` (AIC) or ``N ln(SSE/N) + p ln N`` (BIC)."""
    if not (math.isfinite(sse) and sse > 0):
        return -math.inf if sse == 0 else math.inf
    base = n * math.log(sse / n)
    return base + (2.0 * p if kind == "aic" else p * math.log(n))


def _task(item):
    """Worker: fit one structure (estimation records from the pool state)."""
    from nnbc.parallel import get_state

    st, stage = item
    est, opts = get_state("ident_est"), get_state("ident_opts")
    t0 = time.perf_counter()
    try:
        fit = fit_structure(est, st, opts)
    except ValueError as exc:
        return None, str(exc).splitlines()[0] if str(exc) else type(exc).__name__, \
            time.perf_counter() - t0
    return fit, "", time.perf_counter() - t0


def _init(est, opts):
    from nnbc.parallel import set_state

    set_state(ident_est=est, ident_opts=opts)


class _Progress:
    """tqdm when installed and stderr is a terminal, otherwise one line per tenth."""

    def __init__(self, total: int, desc: str, enabled: bool):
        self.total, self.n, self.enabled, self.desc = total, 0, enabled, desc
        self.bar = None
        if enabled and sys.stderr.isatty():  # no carriage returns into a file
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, desc=desc, unit="fit", file=sys.stderr,
                                leave=True, dynamic_ncols=True)
            except ImportError:
                pass

    def update(self, label: str):
        self.n += 1
        if self.bar is not None:
            self.bar.set_postfix_str(label, refresh=False)
            self.bar.update(1)
        elif self.enabled and (self.n == self.total or self.n % max(1, self.total // 10) == 0):
            print(f"{self.desc}: {self.n}/{self.total} fits", file=sys.stderr, flush=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def grid(inputs=DEFAULT_INPUTS, outputs=DEFAULT_OUTPUTS, nb=DEFAULT_NB, nf=DEFAULT_NF,
         nk=DEFAULT_NK, integrator: bool = False) -> tuple[list, list, list]:
    """Validated search grid: (linear structures of stage 1, inputs, outputs)."""
    for s in inputs:
        parse_nl(s, "input")
    for s in outputs:
        parse_nl(s, "output")
    if not (inputs and outputs and nb and nf and nk):
        raise InputError("empty search grid", source="--search")
    lin = [Structure(b, f, k, "none", "poly1", integrator)
           for b in sorted(set(nb)) for f in sorted(set(nf)) for k in sorted(set(nk))]
    return lin, list(inputs), list(outputs)


def search(est: list, opts: Options | None = None, inputs=DEFAULT_INPUTS,
           outputs=DEFAULT_OUTPUTS, nb=DEFAULT_NB, nf=DEFAULT_NF, nk=DEFAULT_NK,
           integrator: bool = False, criterion: str = "aic", keep: int = 3,
           workers: int = 1, progress: bool = True) -> SearchResult:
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
    criterion : {"aic", "bic"}
    keep : int
        Linear blocks of stage 1 carried to stage 2.
    workers : int
        Processes (``nnbc.parallel``).
    progress : bool
        Progress bar on stderr.

    Returns
    -------
    SearchResult
    """
    from nnbc.parallel import Pool

    opts = opts or Options()
    if criterion not in ("aic", "bic"):
        raise InputError(f"expected aic or bic, got {criterion!r}", source="--criterion")
    if keep < 1:
        raise InputError(f"must be at least 1, got {keep}", source="--search-keep")
    t0 = time.perf_counter()
    lin, ins, outs = grid(inputs, outputs, nb, nf, nk, integrator)
    n = int(sum(r.n for r in est))
    sse_scale = 1.0
    fopts = Options(**{**opts.__dict__, "strict": False})
    cands: dict[Structure, Candidate] = {}
    fits: dict[Structure, Fit] = {}

    def run(items, desc, pool):
        bar = _Progress(len(items), desc, progress)
        try:
            for (st, stage), (fit, err, dt) in pool.imap(_task, items):
                c = Candidate(st, stage, error=err, elapsed=dt)
                if fit is not None:
                    sse = 2.0 * fit.cost * sse_scale
                    c.cost, c.status, c.fit_est = fit.cost, fit.status, fit.fit_est
                    c.n_params = fit.par.n
                    c.criterion = (criterion_value(criterion, n, sse, fit.par.n)
                                   if fit.stable else math.inf)
                    if not fit.stable:
                        c.error = f"unstable (pole modulus {fit.max_pole:.4g})"
                    fits[st] = fit
                cands[st] = c
                bar.update(st.label())
        finally:
            bar.close()

    # the fit's cost is 0.5 sum((e / std(y))^2): SSE = 2 cost std(y)^2
    y_all = np.concatenate([r.y for r in est])
    sse_scale = float(np.std(y_all)) ** 2 or 1.0
    with Pool(workers, _init, (est, fopts)) as pool:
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
                    st = Structure(ls.nb, ls.nf, ls.nk, i, o, integrator)
                    if st not in cands:
                        stage2.append((st, 2))
        run(stage2, "search: nonlinear structures", pool)
    ranking = sorted(cands.values(), key=lambda c: (c.criterion, c.structure.label()))
    best = next((c for c in ranking if math.isfinite(c.criterion)), None)
    warnings = _nested_warnings(cands)
    if best is None:
        raise InputError("no structure of the search grid could be fitted", source="--search")
    if fits[best.structure].budget_hit:
        warnings.append(f"the chosen structure {best.structure.label()} stopped on its "
                        f"evaluation budget (--max-nfev {opts.max_nfev})")
    return SearchResult(criterion=criterion, ranking=ranking, best=fits[best.structure],
                        warnings=warnings, elapsed=time.perf_counter() - t0)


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
    lines = [f"| rank | structure | {result.criterion.upper()} | est. fit % | parameters |"
             " status |", "|---|---|---|---|---|---|"]
    for i, c in enumerate(result.ranking[:top], 1):
        crit = f"{c.criterion:.2f}" if math.isfinite(c.criterion) else "-"
        fe = f"{c.fit_est:.2f}" if math.isfinite(c.fit_est) else "-"
        status = c.error or ("budget" if c.status == 0 else "converged")
        lines.append(f"| {i} | {c.structure.label()} | {crit} | {fe} | {c.n_params} | "
                     f"{status.replace('|', '/')} |")
    return "\n".join(lines) + "\n"
