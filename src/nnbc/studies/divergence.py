"""The long-horizon studies of the paper's NN laws: the 60 s repeated-pulse divergence
check and the sign diagnosis of law (15) (``nnbc reproduce`` / ``nnbc run``; the tables and
figures are :mod:`nnbc.report.nn`'s).

* :func:`long_plan` / :func:`long_check`: every seed of the chosen compensators on a
  ``duration`` s pulse train with period 8 s, per condition; a law that keeps its 8 s
  runs can still diverge here.
* :func:`sign_diagnosis`: ``nn-paper`` (``tau_hat = W^T sigma``) against ``nn-sat``
  (``tau_hat = x - W^T sigma``) with the weight norms traced every 1000 samples.
"""

from __future__ import annotations

import time

import numpy as np

from nnbc.compensators.nn import NNPaper, NNSat
from nnbc.kernels.nn import layout
from nnbc.scenario.references import make_reference, time_grid
from nnbc.sim.simulate import ReferenceSet, simulate, simulate_sets

__all__ = ["BEST", "SIGMA", "PAPER", "has_paper_nn", "pulse_train", "trace_run",
           "sign_diagnosis", "long_plan", "long_check", "long_task"]

#: The corrected variant whose divergence the check looks for first.
BEST = "nn-tracking"
#: nn-tracking with constant leakage: the long-horizon fix (docs/robustness.md)
SIGMA = "nn-tracking-sigma"
#: The laws as printed.
PAPER = "nn-paper"


def has_paper_nn(scn) -> bool:
    """Whether the scenario has a variant of the paper's NN (eqs. 9-16)."""
    return any(isinstance(c, NNPaper) for c in scn.compensators.values())


def pulse_train(duration: float, ts: float, period: float = 8.0):
    """``(t, ref)``: the pulse experiment repeated every ``period`` s for ``duration`` s."""
    t = time_grid(duration, ts)
    return t, make_reference(t, "pulse", {"amplitude": 1.0, "period": period})


def trace_run(scn, comp, ref, edges, seed=0, chunk=1000):
    """A run with the weight norms ``|W|``, ``|Wi|`` sampled every ``chunk`` samples:
    ``(result, t [s], |W|, |Wi|)``."""
    lay = layout(comp.n1, comp.n2)
    tw, nW, nWi = [], [], []

    def hook(k, cs):
        tw.append(k * scn.plant.ts)
        nW.append(float(np.linalg.norm(cs[lay["W"]:lay["Wi"]])))
        nWi.append(float(np.linalg.norm(cs[lay["Wi"]:lay["tail"]])))

    res = simulate(scn.plant, scn.lead, comp, ref, edges=edges, seed=seed, chunk=chunk,
                   on_chunk=hook, decim=10)
    return res, np.array(tw), np.array(nW), np.array(nWi)


def sign_diagnosis(scn, duration: float = 60.0) -> list[dict]:
    """Law (15)'s sign: ``nn-paper`` and ``nn-sat`` on the nominal zone for ``duration``
    s of the pulse train, seed 0.  One dict per variant: ``name``, the RMS of
    ``E = r - tau_hat`` over the first and the last 8 s, the weight-norm traces and the
    logged ``r`` and ``tau_hat``, and the run's divergence."""
    t, ref = pulse_train(duration, scn.plant.ts)
    a0, b0 = scn.plant.edges
    out = []
    for comp in (NNPaper(), NNSat()):
        res, tw, nW, nWi = trace_run(scn, comp, ref, (a0, b0))
        E = res.r - res.diag[:, 1]
        first = np.abs(E[res.t < 8.0])
        last = np.abs(E[res.t >= res.t[-1] - 8.0])
        out.append({"name": comp.name, "rms_E_first": float(np.sqrt(np.mean(first ** 2))),
                    "rms_E_last": float(np.sqrt(np.mean(last ** 2))),
                    "diverged": res.diverged, "fault_time": res.fault_time,
                    "cause": res.cause, "t": res.t, "r": res.r, "tau_hat": res.diag[:, 1],
                    "tw": tw, "W": nW, "Wi": nWi, "duration": duration})
    return out


def long_task(comp_name, cnames, seeds, duration):
    """The runs of one compensator of the divergence check, for its conditions and every
    seed, in lanes (the conditions differ only in the zone edges), in a worker initialised
    by :func:`nnbc.studies.experiments.init_worker` (the pulse train is built once per
    worker).  Returns the runs' summaries, condition by condition."""
    from nnbc.parallel import get_state, set_state
    from nnbc.studies.experiments import _same_inputs

    scn = get_state("scenario")
    key = f"pulse_train_{duration!r}"
    if get_state(key) is None:
        set_state(**{key: pulse_train(duration, scn.plant.ts)})
    t, ref = get_state(key)
    # every input of each condition (noise, quantisation, hysteresis, saturation, dropout,
    # spikes), not only its zone edges; conditions that differ only in the edges share
    # one call
    kws = [scn.conditions[c].inputs(scn.plant, t, scn.noise_std, scn.u_limits).kwargs()
           for c in cnames]
    out = [None] * len(cnames)
    todo = list(range(len(cnames)))
    while todo:
        batch = [i for i in todo if _same_inputs(kws[todo[0]], kws[i])]
        todo = [i for i in todo if i not in batch]
        kw = dict(kws[batch[0]])
        kw.pop("edges")
        sets = [ReferenceSet(ref, seeds, kws[i]["edges"], [{"seed": s} for s in seeds])
                for i in batch]
        for i, rs in zip(batch, simulate_sets(scn.plant, scn.lead, scn.compensators[comp_name],
                                              sets, decim=50, **kw), strict=True):
            out[i] = rs
    return [r.summary() for rs in out for r in rs]


def long_plan(scn, seeds: int | None = None, duration: float = 60.0, plan=None):
    """``(plan, seeds, jobs)`` of the divergence check on a ``duration`` s repeated pulse
    train (period 8 s): ``plan`` the (compensator, condition) pairs, one deferred call
    per compensator (consecutive entries of the plan; all their conditions and seeds), for
    :func:`nnbc.parallel.run_jobs` on a pool initialised with
    :func:`nnbc.studies.experiments.init_worker`."""
    seeds = scn.seeds if seeds is None else seeds
    plan = plan or ([(BEST, c) for c in scn.conditions] + [(SIGMA, c) for c in scn.conditions]
                    + [(PAPER, "nominal")])
    plan = [(c, n) for c, n in plan if c in scn.compensators and n in scn.conditions]
    jobs = []
    for comp, cname in plan:
        if jobs and jobs[-1][1][0] == comp:
            jobs[-1][1][1].append(cname)
        else:
            jobs.append((long_task, (comp, [cname], list(range(seeds)), duration), {}))
    return plan, seeds, jobs


def long_check(scn, seeds: int | None = None, duration: float = 60.0, plan=None, pool=None):
    """The divergence check on its own: ``(plan, seeds, results, elapsed seconds)``, the
    results grouped as :func:`long_plan`'s jobs (render them with
    :func:`nnbc.report.nn.long_summary`)."""
    from nnbc.parallel import Pool, run_jobs
    from nnbc.studies.experiments import init_worker

    plan, seeds, jobs = long_plan(scn, seeds, duration, plan)
    t0 = time.perf_counter()
    res = run_jobs(jobs, pool or Pool(1, init_worker, (scn,)))
    return plan, seeds, res, time.perf_counter() - t0
