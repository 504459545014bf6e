"""Run a scenario: every condition x experiment x compensator (x seed)."""

from __future__ import annotations

import sys
import time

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
    cond = scn.conditions[cname]
    exp = scn.experiments[ename]
    comp = scn.compensators[pname]
    t, ref = exp.reference(scn.plant.ts)
    meta = {"scenario": scn.name, "condition": cname, "reference": ename,
            "reference_kind": exp.kind, "compensator": pname, "seed": int(seed),
            "offset": cond.offset}
    kw, events = cond.inputs(scn.plant, t, scn.noise_std, scn.u_limits)
    meta["events"] = events
    return simulate(scn.plant, scn.lead, comp, ref, seed=seed, decim=decim or scn.decimate,
                    meta=meta, **kw)


def init_worker(scn):
    """Pool initializer: the scenario in the worker, the compiled loop loaded once."""
    set_state(scenario=scn)
    simulate(scn.plant, scn.lead, None, scn.experiments[next(iter(scn.experiments))]
             .reference(scn.plant.ts)[1][:16])  # load the compiled loop once


def _run_task(task):
    case, keep_traces = task
    res = run_case(get_state("scenario"), *case)
    return res if keep_traces else res.summary()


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
    tasks = [(c, traces == "all" or c[3] == 0) for c in cases]
    own = pool is None
    pool = pool or Pool(workers, init_worker, (scn,))
    try:
        results = list(_collect(pool.imap(_run_task, tasks), len(cases), progress))
    finally:
        if own:
            pool.close()
    done = {task[0]: res for task, res in results}
    return [done[c] for c in cases]


def _collect(pairs, total, progress):
    t0 = time.perf_counter()
    for i, pair in enumerate(pairs):
        yield pair
        if progress:
            el = time.perf_counter() - t0
            eta = el / (i + 1) * (total - i - 1)
            sys.stderr.write(f"\r  run {i + 1}/{total}  {el:5.1f} s elapsed, "
                             f"ETA {eta:5.1f} s ")
            sys.stderr.flush()
    if progress and total:
        sys.stderr.write("\n")
