"""Run a scenario: every condition x experiment x compensator (x seed)."""

from __future__ import annotations

import numpy as np

from nnbc.parallel import Pool, get_state, set_state
from nnbc.scenario.spec import Scenario
from nnbc.sim.simulate import ReferenceSet, simulate, simulate_sets


def run_cases(scn: Scenario):
    """The cases of a scenario, in a fixed order: (condition, experiment, compensator, seed)."""
    for cond_name in scn.conditions:
        for ename in scn.experiments:
            for pname, comp in scn.compensators.items():
                for seed in scn.seeds_for(comp):
                    yield cond_name, ename, pname, seed


def run_case(scn: Scenario, cond_name: str, ename: str, pname: str, seed: int, decim=None):
    """One run of the scenario."""
    return run_seeds(scn, cond_name, ename, pname, [seed], decim)[0]


def run_seeds(scn: Scenario, cond_name: str, ename: str, pname: str, seeds, decim=None):
    """The runs of one condition x experiment x compensator for every seed in ``seeds``
    (NN compensators advance in lanes, :mod:`nnbc.sim.lanes`: the same results as one run
    per seed)."""
    return run_conditions(scn, ename, pname, [(cond_name, seeds)], decim)[0]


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
    for cond_name, seeds in cond_seeds:
        cond = scn.conditions[cond_name]
        ci = cond.inputs(scn.plant, t, scn.noise_std, scn.u_limits)
        kw, events = ci.kwargs(), ci.events
        metas = [{"scenario": scn.name, "condition": cond_name, "reference": ename,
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


def prepare(scn) -> None:
    """Load the compiled loops this scenario uses (the single-run loop; the lanes loop
    if an NN compensator runs in lanes) and fill the compensators' design caches (the
    integral gains of :func:`~nnbc.model.lead.design_integral`) in this process: workers
    forked after it inherit them instead of each loading and computing them again."""
    from nnbc.compensators.base import Context
    from nnbc.sim.lanes import MIN_LANES, lanes_supported
    from nnbc.sim.loop import Loop, rngs

    ref = scn.experiments[next(iter(scn.experiments))].reference(scn.plant.ts)[1][:16]
    simulate(scn.plant, scn.lead, None, ref)  # the single-run loop
    ctx = Context(scn.plant, scn.lead, scn.plant.ts)
    laned = None
    for comp in scn.compensators.values():
        comp.pack(ctx, rngs(0)[0])  # its design (cached per plant and lead)
        if laned is None and lanes_supported(Loop(scn.plant, scn.lead, comp, 16)):
            laned = comp
    if laned is not None:
        simulate_sets(scn.plant, scn.lead, laned,
                      [ReferenceSet(ref, list(range(MIN_LANES)))],
                      noise_std=scn.noise_std, u_limits=scn.u_limits)


def init_worker(scn):
    """Pool initializer: the scenario in the worker, the compiled loops loaded once
    (:func:`prepare`; already done if the worker was forked from a prepared process)."""
    set_state(scenario=scn)
    prepare(scn)


def _run_task(task):
    """One group of runs (an experiment x compensator, its conditions and their seeds):
    ``[(case, result)]``, the time series kept where ``keep`` says so."""
    ename, pname, cond_seeds, keep = task
    res = run_conditions(get_state("scenario"), ename, pname, cond_seeds)
    return [((cond_name, ename, pname, s), r if k else r.summary())
            for (cond_name, seeds), rs, ks in zip(cond_seeds, res, keep, strict=True)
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
