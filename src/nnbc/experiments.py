"""Run a scenario: every condition x experiment x compensator (x seed)."""

from __future__ import annotations

import sys
import time

from .lanes import simulate_lanes
from .parallel import Pool, get_state, set_state
from .scenario import Scenario
from .simulate import simulate


def run_cases(scn: Scenario):
    """The cases of a scenario, in a fixed order: (condition, experiment, compensator, seed)."""
    for cname in scn.conditions:
        for ename in scn.experiments:
            for pname, comp in scn.compensators.items():
                for seed in scn.seeds_for(comp):
                    yield cname, ename, pname, seed


def run_case(scn: Scenario, cname: str, ename: str, pname: str, seed: int, decim=None):
    """One run of the scenario."""
    return run_seeds(scn, cname, ename, pname, [seed], decim)[0]


def run_seeds(scn: Scenario, cname: str, ename: str, pname: str, seeds, decim=None):
    """The runs of one condition x experiment x compensator for every seed in ``seeds``
    (NN compensators advance in lanes, :mod:`nnbc.lanes`: the same results as one run
    per seed)."""
    cond = scn.conditions[cname]
    exp = scn.experiments[ename]
    comp = scn.compensators[pname]
    t, ref = exp.reference(scn.plant.ts)
    kw, events = cond.inputs(scn.plant, t, scn.noise_std, scn.u_limits)
    metas = [{"scenario": scn.name, "condition": cname, "reference": ename,
              "reference_kind": exp.kind, "compensator": pname, "seed": int(seed),
              "offset": cond.offset, "events": events} for seed in seeds]
    decim = decim or scn.decimate
    if len(seeds) == 1:
        return [simulate(scn.plant, scn.lead, comp, ref, seed=seeds[0], decim=decim,
                         meta=metas[0], **kw)]
    return simulate_lanes(scn.plant, scn.lead, comp, ref, seeds, decim=decim, metas=metas,
                          **kw)


def init_worker(scn):
    """Pool initializer: the scenario in the worker, the compiled loop loaded once."""
    set_state(scenario=scn)
    simulate(scn.plant, scn.lead, None, scn.experiments[next(iter(scn.experiments))]
             .reference(scn.plant.ts)[1][:16])  # load the compiled loop once


def _run_task(task):
    """One group of runs (a condition x experiment x compensator and its seeds):
    ``[(case, result)]``, the time series kept where ``keep`` says so."""
    cname, ename, pname, seeds, keep = task
    res = run_seeds(get_state("scenario"), cname, ename, pname, seeds)
    return [((cname, ename, pname, s), r if k else r.summary())
            for s, r, k in zip(seeds, res, keep, strict=True)]


def run_scenario(scn: Scenario, progress: bool = True, workers: int = 1,
                 traces: str = "all", pool: Pool | None = None):
    """All runs of ``scn`` (list of SimResult, in :func:`run_cases` order), on ``workers``
    local processes, with a progress line on stderr.

    ``traces="seed0"`` keeps the time series only for seed 0 (the representative runs
    of the figures); the other runs keep their metrics (:meth:`SimResult.summary`), which
    keeps the memory of a 500-run scenario small.  ``pool``: an open :class:`Pool`
    initialised with :func:`init_worker` (else one is made for this call).
    """
    cases = list(run_cases(scn))
    groups: dict = {}
    for c in cases:
        groups.setdefault(c[:3], []).append(c[3])
    tasks = [(*g, seeds, [traces == "all" or s == 0 for s in seeds])
             for g, seeds in groups.items()]
    own = pool is None
    pool = pool or Pool(workers, init_worker, (scn,))
    try:
        results = list(_collect(pool.imap(_run_task, tasks), len(cases), progress))
    finally:
        if own:
            pool.close()
    done = dict(results)
    return [done[c] for c in cases]


def _collect(groups, total, progress):
    t0 = time.perf_counter()
    i = 0
    for _task, group in groups:
        for pair in group:
            yield pair
        i += len(group)
        if progress:
            el = time.perf_counter() - t0
            eta = el / i * (total - i)
            sys.stderr.write(f"\r  run {i}/{total}  {el:5.1f} s elapsed, "
                             f"ETA {eta:5.1f} s ")
            sys.stderr.flush()
    if progress and total:
        sys.stderr.write("\n")
