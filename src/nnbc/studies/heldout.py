"""``nnbc heldout``: every compensator on references and zones nobody tuned to
(docs/heldout.md).

The split is fixed: settings of any compensator may be chosen on the paper's pulse
experiment only (``scenario.default()``, experiment ``pulse``, its three conditions);
everything here is held out and only reported.

Suite: every registered compensator (default options) x the reference families
:data:`FAMILIES` (random staircase, multisine, small slow triangle) x the zone conditions
:data:`ZONES` (nominal, shifted by +-0.08, width x0.6 and x1.5; the identified model the
compensators are built from stays nominal) x the LVDT noise levels :data:`NOISES`
x ``seeds`` seeds.  Seed ``i`` draws the NN initial weights and the noise (as everywhere in
nnbc) and the reference realisation ``REF_SEED0 + i`` (staircase levels and holds,
multisine phases: seeds of their own, never used for tuning).  Then 10-minute flights
(``robustness.FLIGHT_CONDITION``: fluid 20 -> 110 degC, noise 1e-3) for :data:`FLIGHT_COMPS`,
and the paper's pulse and sine experiments for the comparison with today's variants.
"""

from __future__ import annotations

import math
import time

import numpy as np

#: The held-out reference families: kind, duration [s], options.
FAMILIES = {
    "staircase": ("staircase", 40.0, {"level_min": -0.8, "level_max": 0.8, "hold_min": 1.0,
                                      "hold_max": 3.0}),
    "multisine": ("multisine", 20.0, {"amplitude": 0.5, "f_min": 0.1, "f_max": 2.0,
                                      "components": 6}),
    "triangle": ("triangle", 20.0, {"amplitude": 0.25, "frequency": 0.1, "phase_deg": 90.0}),
}
#: Families whose realisation depends on the reference seed.
SEEDED = ("staircase", "multisine")
#: Zone conditions (environment keys).
ZONES = {"nominal": {}, "shift+0.08": {"offset": 0.08}, "shift-0.08": {"offset": -0.08},
         "width0.6": {"width_scale": 0.6}, "width1.5": {"width_scale": 1.5}}
#: LVDT noise standard deviations.
NOISES = {"noise0": 0.0, "noise1e-3": 1e-3}
#: The suite's own reference seeds start here (seed i -> reference seed REF_SEED0 + i).
REF_SEED0 = 1000
#: Logged every DECIM-th sample (integral metrics exact; plateau errors from the logs).
DECIM = 10
#: Compensators run on the 10-minute flight (the others: ``nnbc robustness``).
FLIGHT_COMPS = ("nn-zone", "lead-integral", "constant-bias", "nn-tracking-sigma")
NEW = "nn-zone"
LEAD_INTEGRAL = "lead-integral"
CONSTANT = "constant-bias"


def family_reference(family: str, ts: float, ref_seed: int, duration: float | None = None):
    """``(t, ref)`` of a held-out family for one reference seed."""
    from nnbc.scenario.references import make_reference, time_grid

    kind, dur, opts = FAMILIES[family]
    opts = dict(opts)
    if family in SEEDED:
        opts["seed"] = int(ref_seed)
    t = time_grid(duration or dur, ts)
    return t, make_reference(t, kind, opts, where=f"heldout.{family}")


def _base():
    from nnbc.scenario.spec import default

    return default()


def _init_worker():
    from nnbc.parallel import set_state
    from nnbc.sim.simulate import simulate

    scn = _base()
    set_state(heldout_scn=scn)
    simulate(scn.plant, scn.lead, None, np.zeros(16))  # load the compiled loop once


def _comp(name):
    from nnbc.compensators import make_compensator

    return make_compensator(name, {})


def _record(res, **meta) -> dict:
    m = res.metrics or {}
    rec = dict(meta, diverged=res.diverged, fault_time=res.fault_time, cause=res.cause)
    for k in ("iae", "rms_error", "max_abs_error", "sse_mean", "tv_command",
              "null_bias_estimate", "edge_lower_estimate", "edge_upper_estimate"):
        rec[k] = m.get(k)
    return rec


def run_task(task):
    """One group of the suite: a family x compensator x noise level, every zone and seed
    (``simulate_sets``: NN variants in lanes).  Returns ``(records, traces)``; traces
    (decimated t, ref, y, u) for seed 0 only."""
    from nnbc.model import environment as env
    from nnbc.parallel import get_state
    from nnbc.sim.simulate import ReferenceSet, simulate_sets

    family, cname, noise_name, seeds, duration = task
    scn = get_state("heldout_scn") or _base()
    comp = _comp(cname)
    ts = scn.plant.ts
    refs = {s: family_reference(family, ts, REF_SEED0 + s, duration) for s in seeds}
    t = refs[seeds[0]][0]
    a0, b0 = scn.plant.edges
    sets, keys = [], []
    for zname, vals in ZONES.items():
        env.validate(vals)
        shift = env.zone_shift(vals, t)
        edges = env.true_edges(vals, a0, b0, shift)
        for s in seeds:
            sets.append(ReferenceSet(refs[s][1], [s], edges, [{"condition": zname}]))
            keys.append((zname, s, edges))
    res = simulate_sets(scn.plant, scn.lead, comp, sets, noise_std=NOISES[noise_name],
                        decim=DECIM)
    recs, traces = [], {}
    for (zname, s, edges), (r,) in zip(keys, res, strict=True):
        a, b = (float(np.mean(x)) for x in edges)
        recs.append(_record(r, family=family, zone=zname, noise=noise_name, compensator=cname,
                            seed=s, ref_seed=REF_SEED0 + s if family in SEEDED else None,
                            true_a=a, true_b=b, duration=round(len(t) * ts, 9)))
        if s == seeds[0]:
            traces[(family, zname, noise_name, cname)] = (r.t, r.ref, r.y, r.u)
    return recs, traces


def flight_task(task):
    """The 10-minute flight of one compensator, every seed (``robustness``'s profile and
    condition, streamed)."""
    from nnbc.parallel import get_state
    from nnbc.scenario.references import flight_profile
    from nnbc.studies.robustness import FLIGHT_CONDITION, FLIGHT_DECIM, simulate_streamed_seeds

    cname, seeds, duration = task
    scn = get_state("heldout_scn") or _base()
    n = int(round(duration / scn.plant.ts))
    ref, _ = flight_profile(n, scn.plant.ts, 0)
    vals = dict(FLIGHT_CONDITION, temperature_ramp_end=0.75 * duration)
    res = simulate_streamed_seeds(scn.plant, scn.lead, _comp(cname), ref, vals, seeds,
                                  decim=FLIGHT_DECIM)
    return [_record(r, family="flight", zone="thermal 20->110 degC", noise="noise1e-3",
                    compensator=cname, seed=s, duration=duration)
            for s, r in zip(seeds, res, strict=True)]


def paper_task(task):
    """The paper's pulse (the tuning set) and sine experiments of one compensator."""
    from dataclasses import replace

    from nnbc.studies.experiments import run_conditions

    cname, seeds = task
    scn = _base()
    comp = _comp(cname)
    scn = replace(scn, compensators={cname: comp}, seeds=seeds)
    recs = []
    for ename in ("pulse", "sine"):
        cs = [(c, scn.seeds_for(comp)) for c in scn.conditions]
        for (c, ss), rs in zip(cs, run_conditions(scn, ename, cname, cs), strict=True):
            for s, r in zip(ss, rs, strict=True):
                recs.append(_record(r, family=f"paper-{ename}", zone=c, noise="noise0",
                                    compensator=cname, seed=s))
    return recs


def _call(item):
    kind, task = item
    return {"suite": run_task, "flight": flight_task, "paper": paper_task}[kind](task)


def run_suite(seeds: int = 5, workers: int = 1, quick: bool = False, quiet: bool = False,
              compensators=None) -> dict:
    """Run the held-out suite (docs/heldout.md): every compensator on references and
    conditions nobody tuned to.

    Parameters
    ----------
    seeds : int
        Seeds per case (the references' own seeds are fixed).
    workers : int
        Local processes.
    quick : bool
        Shortened references (8 s staircase, 6 s others) and 60 s flights, for tests.
    quiet : bool
        No progress line.
    compensators : list of str, optional
        A subset of the registered compensators (default: all).

    Returns
    -------
    dict
        ``{"records", "flights", "paper", "traces", "names", "elapsed"}`` (the report is
        :func:`nnbc.report.heldout.write_report`).
    """

    from nnbc.compensators import COMPENSATORS
    from nnbc.errors import InputError
    from nnbc.parallel import Pool

    if seeds < 1:
        raise InputError(f"must be at least 1, got {seeds}", source="--seeds")
    names = list(compensators or COMPENSATORS)
    for n in names:
        if n not in COMPENSATORS:
            raise InputError(f"unknown compensator {n!r} (known: {', '.join(COMPENSATORS)})",
                             source="--compensators")
    from nnbc.progress import Progress

    sd = list(range(seeds))
    tasks, work = [], []  # work: simulated seconds of each task (the progress weights)
    for fam in FAMILIES:
        dur = (8.0 if fam == "staircase" else 6.0) if quick else None
        for cname in names:
            for nz in NOISES:
                tasks.append(("suite", (fam, cname, nz, sd, dur)))
                work.append((dur or FAMILIES[fam][1]) * len(ZONES) * seeds)
    fdur = 60.0 if quick else 600.0
    for cname in FLIGHT_COMPS:
        if cname in names:  # every seed: the noise differs per seed
            tasks.append(("flight", (cname, sd, fdur)))
            work.append(fdur * seeds)
    for cname in names:
        tasks.append(("paper", (cname, seeds)))
        work.append(8.0 * 6 * seeds)  # two 8 s experiments x three conditions
    t0 = time.perf_counter()
    prog = Progress(sum(work), "heldout", enabled=not quiet, runs=len(tasks))
    recs, flights, paper, traces = [], [], [], {}
    with Pool(workers, _init_worker) as pool:
        for i, ((kind, _), res) in enumerate(pool.imap(_call, tasks), 1):
            if kind == "suite":
                recs += res[0]
                traces.update(res[1])
            elif kind == "flight":
                flights += res
            else:
                paper += res
            prog.advance(work[i - 1], what=f"{kind} group")
    prog.done()
    order = {n: i for i, n in enumerate(names)}
    fams = list(FAMILIES)
    zones = list(ZONES)
    recs.sort(key=lambda r: (fams.index(r["family"]), zones.index(r["zone"]), r["noise"],
                             order[r["compensator"]], r["seed"]))
    flights.sort(key=lambda r: (order[r["compensator"]], r["seed"]))
    paper.sort(key=lambda r: (r["family"], r["zone"], order[r["compensator"]], r["seed"]))
    return {"records": recs, "flights": flights, "paper": paper, "traces": traces,
            "names": names, "seeds": seeds, "quick": quick,
            "elapsed": time.perf_counter() - t0, "flight_duration": fdur}


def stats(vals):
    """Mean and standard deviation of the finite values (None, None if there are none)."""
    vals = [v for v in vals if v is not None and math.isfinite(v)]
    if not vals:
        return None, None
    return float(np.mean(vals)), float(np.std(vals))


def estimate_traces(family: str = "staircase", seed: int = 0, comp_name: str = NEW,
                    noise_std: float = 0.0, every: int = 100):
    """The edge estimates of ``comp_name`` over one held-out run per zone condition (seed
    ``seed``, noise ``noise_std``), sampled every ``every`` samples from the compensator
    state: ``{zone: (t, a_hat, b_hat, a_true, b_true, t_log, ref, y)}`` (for the
    identifiability figure of docs/heldout.md)."""
    from nnbc.model import environment as env
    from nnbc.sim.simulate import simulate

    scn = _base()
    comp = _comp(comp_name)
    t, ref = family_reference(family, scn.plant.ts, REF_SEED0 + seed)
    a0, b0 = scn.plant.edges
    out = {}
    for zname, vals in ZONES.items():
        edges = env.true_edges(vals, a0, b0, env.zone_shift(vals, t))
        tk, ah, bh = [], [], []

        def hook(k, cs, tk=tk, ah=ah, bh=bh):
            tk.append(k * scn.plant.ts)
            est = comp.estimates(None, cs)
            ah.append(est["edge_lower_estimate"])
            bh.append(est["edge_upper_estimate"])

        res = simulate(scn.plant, scn.lead, comp, ref, edges=edges, noise_std=noise_std,
                       seed=seed, chunk=every, on_chunk=hook, decim=every)
        out[zname] = (np.array(tk), np.array(ah), np.array(bh), float(np.mean(edges[0])),
                      float(np.mean(edges[1])), res.t, res.ref, res.y)
    return out
