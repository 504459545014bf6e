"""Run a scenario: every condition x experiment x compensator (x seed)."""

from __future__ import annotations

import sys
import time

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


def run_scenario(scn: Scenario, progress: bool = True):
    """All runs of ``scn`` (list of SimResult), with a progress line on stderr."""
    cases = list(run_cases(scn))
    results = []
    t0 = time.perf_counter()
    for i, case in enumerate(cases):
        results.append(run_case(scn, *case))
        if progress:
            el = time.perf_counter() - t0
            eta = el / (i + 1) * (len(cases) - i - 1)
            sys.stderr.write(f"\r  run {i + 1}/{len(cases)}  {el:5.1f} s elapsed, "
                             f"ETA {eta:5.1f} s ")
            sys.stderr.flush()
    if progress and cases:
        sys.stderr.write("\n")
    return results
