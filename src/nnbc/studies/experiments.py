"""Run a scenario: every condition x experiment x compensator (x seed)."""

from __future__ import annotations

import numpy as np

from nnbc.parallel import Pool, get_state, set_state
from nnbc.scenario.spec import Scenario
from nnbc.sim.simulate import ReferenceSet, simulate, simulate_sets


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
    return run_conditions(scn, ename, pname, [(cname, seeds)], decim)[0]


def _same_inputs(kw1: dict, kw2: dict) -> bool:
    """Whether two conditions' simulate() inputs agree in everything but the zone edges
    (then their runs can share lanes)."""
    if kw1.keys() != kw2.keys():
        return False
    for k in kw1:
        if k == "edges":
            continue
        x, y = kw1[k], kw2[k]
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            same = x is not None and y is not None and np.array_equal(x, y)
        else:
            same = x == y
        if not same:
            return False
    return True


def run_conditions(scn: Scenario, ename: str, pname: str, cond_seeds, decim=None):
    """The runs of one experiment x compensator for several ``(condition, seeds)``: one
    list of results per entry, in order.  Conditions that differ only in the true zone
    edges share lanes (one compiled call for all their seeds)."""
    exp = scn.experiments[ename]
    comp = scn.compensators[pname]
    t, ref = exp.reference(scn.plant.ts)
    decim = decim or scn.decimate
    entries = []
    for cname, seeds in cond_seeds:
        cond = scn.conditions[cname]
        ci = cond.inputs(scn.plant, t, scn.noise_std, scn.u_limits)
        kw, events = ci.kwargs(), ci.events
        metas = [{"scenario": scn.name, "condition": cname, "reference": ename,
                  "reference_kind": exp.kind, "compensator": pname, "seed": int(seed),
                  "offset": cond.offset, "events": events} for seed in seeds]
        entries.append((list(seeds), metas, kw))
    out = [None] * len(entries)
    todo = list(range(len(entries)))
    while todo:
        first = todo[0]
        batch = [i for i in todo if _same_inputs(entries[first][2], entries[i][2])]
        todo = [i for i in todo if i not in batch]
        kw = dict(entries[first][2])
        kw.pop("edges", None)
        sets = [ReferenceSet(ref, entries[i][0], entries[i][2].get("edges"), entries[i][1])
                for i in batch]
        for i, res in zip(batch, simulate_sets(scn.plant, scn.lead, comp, sets, decim=decim,
                                               **kw), strict=True):
            out[i] = res
    return out


def init_worker(scn):
    """Pool initializer: the scenario in the worker, the compiled loop loaded once."""
    set_state(scenario=scn)
    simulate(scn.plant, scn.lead, None, scn.experiments[next(iter(scn.experiments))]
             .reference(scn.plant.ts)[1][:16])  # load the compiled loop once


def _run_task(task):
    """One group of runs (an experiment x compensator, its conditions and their seeds):
    ``[(case, result)]``, the time series kept where ``keep`` says so."""
    ename, pname, cond_seeds, keep = task
    res = run_conditions(get_state("scenario"), ename, pname, cond_seeds)
    return [((cname, ename, pname, s), r if k else r.summary())
            for (cname, seeds), rs, ks in zip(cond_seeds, res, keep, strict=True)
            for s, r, k in zip(seeds, rs, ks, strict=True)]


def run_scenario(scn: Scenario, progress: bool = True, workers: int = 1,
                 traces: str = "all", pool: Pool | None = None):
    """Every run of a scenario: conditions x experiments x compensators x seeds.

    Parameters
    ----------
    scn : Scenario
        From :func:`~nnbc.scenario.spec.load` or :func:`~nnbc.scenario.spec.default`.
    progress : bool or nnbc.progress.Progress
        A progress line on stderr (True, False, or a Progress to advance).
    workers : int
        Local processes.
    traces : {"all", "seed0"}
        ``"seed0"`` keeps the time series only for seed 0 (the representative runs of
        the figures); the other runs keep their metrics (:meth:`SimResult.summary`),
        which keeps the memory of a 500-run scenario small.
    pool : nnbc.parallel.Pool, optional
        An open pool initialised with :func:`init_worker` (else one is made).

    Returns
    -------
    list of SimResult
        In :func:`run_cases` order.
    """
    cases = list(run_cases(scn))
    # one task per experiment x compensator: its conditions' runs share lanes
    groups: dict = {}
    for c, e, p, s in cases:
        groups.setdefault((e, p), {}).setdefault(c, []).append(s)
    tasks = [(e, p, list(cs.items()),
              [[traces == "all" or s == 0 for s in seeds] for seeds in cs.values()])
             for (e, p), cs in groups.items()]
    own = pool is None
    pool = pool or Pool(workers, init_worker, (scn,))
    try:
        samples = {(e, p): sum(len(sd) for _, sd in cs) * round(
            scn.experiments[e].duration / scn.plant.ts) for e, p, cs, _k in tasks}
        results = list(_collect(pool.imap(_run_task, tasks), len(cases), progress, samples))
    finally:
        if own:
            pool.close()
    done = dict(results)
    return [done[c] for c in cases]


def _collect(groups, total, progress, samples=None):
    """Pass the results through, advancing ``progress`` (True: a new
    :class:`~nnbc.progress.Progress`; a Progress: that one) by each group's
    samples."""
    from nnbc.progress import Progress

    samples = samples or {}
    if progress is True:
        prog = Progress(sum(samples.values()) or total, "run", runs=total)
    elif progress:
        prog = progress
    else:
        prog = None
    for _task, group in groups:
        for pair in group:
            yield pair
        if prog is not None:
            e, p = _task[0], _task[1]
            prog.advance(samples.get((e, p), len(group)), n=len(group),
                         what=f"{e}, {p}")
    if progress is True and prog is not None:
        prog.done()
