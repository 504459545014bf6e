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

The cases of issue #22 (:func:`case_task`): every compensator x the families
:data:`CASE_FAMILIES` (small random steps, ramps with holds, slow small sine, fast sine)
x the conditions :data:`CASE_CONDITIONS` (narrow and wide zones, one edge moved, a
creeping null, noise with quantisation, pressure with flow gain, every null shape of
docs/model.md) x ``seeds`` seeds ``CASE_SEED0 + i`` (weights, noise and the reference
realisation: seeds of their own, used nowhere else); metrics :func:`hold_error` (steps and
ramps), RMS error (sines), IAE, command TV, faults; plus a 10-minute flight with a real
valve (:data:`FLIGHT_REAL`) for :data:`CASE_FLIGHT_COMPS`.  The report compares each
compensator with the better of lead-integral and nn-zone per case (issue #22's targets).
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
FLIGHT_COMPS = ("nn-zone", "lead-integral", "constant-bias", "nn-tracking-sigma", "nn-null")
NEW = "nn-zone"
#: The compensator issue #22 asks for (compared when it is registered, else skipped).
NULL_COMP = "nn-null"

# ------------------------------------------------------------- issue #22's cases
#: Reference families of the cases: kind, duration [s], options.  The staircase and the
#: trapezoid draw their levels (and holds) from the case seed, the sines their phase.
CASE_FAMILIES = {
    "steps-small": ("staircase", 24.0, {"level_min": -0.12, "level_max": 0.12,
                                        "min_jump": 0.02, "hold_min": 1.0, "hold_max": 3.0}),
    "ramp-hold": ("trapezoid", 24.0, {"rate": 0.4, "hold": 2.0, "level_min": -0.4,
                                      "level_max": 0.4, "min_jump": 0.1}),
    "sine-slow-small": ("sine", 20.0, {"amplitude": 0.1, "frequency": 0.1}),
    "sine-fast": ("sine", 6.0, {"amplitude": 0.2, "frequency": 2.0}),
}
#: Their durations with ``--quick``.
CASE_QUICK = {"steps-small": 8.0, "ramp-hold": 8.0, "sine-slow-small": 5.0, "sine-fast": 2.0}
#: Families whose main error is the hold error (the others: the RMS error).
HOLD_FAMILIES = ("steps-small", "ramp-hold")
#: The LVDT's quantisation: 16 bits over a stroke of 4 position units (the model's valid
#: range reaches -1.9, docs/model.md).
QUANT_16BIT = 4.0 / 2 ** 16
_W = 0.0998  # the identified zone width (b - a, eq. 1)
#: Conditions of the cases (``[conditions.NAME]`` keys; the identified model the
#: compensators are built from stays nominal).
CASE_CONDITIONS = {
    "nominal": {},
    "narrow0.4": {"width_scale": 0.4},
    "wide2.0": {"width_scale": 2.0},
    "upper-edge+0.05": {"offset": 0.025, "width_scale": (_W + 0.05) / _W},
    "creep": {"creep_rate": 0.003},
    "noise-quant": {"noise_std": 3e-3, "quantization": QUANT_16BIT},
    "pressure0.8": {"pressure": 0.8, "flow_gain": math.sqrt(0.8)},
    "smooth": {"null_shape": "smooth"},
    "overlap": {"null_shape": "overlap"},
    "underlap": {"null_shape": "underlap"},
    "sides0.7": {"side_gain_ratio": 0.7},
}
#: Conditions with measurement noise (the TV target is 1.2x there, 2x elsewhere).
NOISY_CONDITIONS = ("noise-quant",)
#: Case seed i is CASE_SEED0 + i: the NN weights, the noise and the reference realisation.
CASE_SEED0 = 22000
#: The flight with a real valve: the thermal flight plus noise with quantisation and a
#: smooth null region.
FLIGHT_REAL = {"temperature": 20.0, "temperature_end": 110.0, "temperature_ramp_start": 0.0,
               "noise_std": 3e-3, "quantization": QUANT_16BIT, "null_shape": "smooth"}
CASE_FLIGHT_COMPS = ("lead-integral", "nn-zone", "nn-null")
#: A hold of the reference counts from this length on [s].
MIN_HOLD = 0.5
#: The fraction at the end of each hold the hold error averages over.
HOLD_FRACTION = 0.2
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

    family, comp_name, noise_name, seeds, duration = task
    scn = get_state("heldout_scn") or _base()
    comp = _comp(comp_name)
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
        recs.append(_record(r, family=family, zone=zname, noise=noise_name, compensator=comp_name,
                            seed=s, ref_seed=REF_SEED0 + s if family in SEEDED else None,
                            true_a=a, true_b=b, duration=round(len(t) * ts, 9)))
        if s == seeds[0]:
            traces[(family, zname, noise_name, comp_name)] = (r.t, r.ref, r.y, r.u)
    return recs, traces


def case_reference(family: str, ts: float, seed: int, duration: float | None = None):
    """``(t, ref)`` of a case family for case seed ``seed`` (levels and holds from it for
    the staircase and the trapezoid, the phase for the sines)."""
    from nnbc.scenario.references import make_reference, time_grid

    kind, dur, opts = CASE_FAMILIES[family]
    opts = dict(opts)
    if kind == "sine":
        opts["phase_deg"] = float(np.random.default_rng(int(seed)).uniform(0.0, 360.0))
    else:
        opts["seed"] = int(seed)
    t = time_grid(duration or dur, ts)
    return t, make_reference(t, kind, opts, where=f"heldout.{family}")


def hold_error(t, ref, y, fraction: float = HOLD_FRACTION, min_hold: float = MIN_HOLD):
    """Mean over the reference's holds (constant for at least ``min_hold`` s) of the mean
    ``|ref - y|`` over each hold's last ``fraction``; None without a hold."""
    t, ref, y = (np.asarray(x, dtype=float) for x in (t, ref, y))
    if len(t) < 2:
        return None
    dt = t[1] - t[0]
    change = np.flatnonzero(np.diff(ref) != 0.0) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(ref)]])
    errs = []
    for k0, k1 in zip(starts, ends, strict=True):
        if (k1 - k0) * dt < min_hold - 0.5 * dt:
            continue
        j0 = k1 - max(1, int(round(fraction * (k1 - k0))))
        errs.append(float(np.mean(np.abs(ref[j0:k1] - y[j0:k1]))))
    return float(np.mean(errs)) if errs else None


def case_task(task):
    """One group of the cases: a family x compensator, every condition and seed
    (conditions that differ only in the zone edges share one ``simulate_sets`` call, NN
    variants in lanes).  Returns the records (one per run)."""
    from nnbc.model import environment as env
    from nnbc.parallel import get_state
    from nnbc.sim.simulate import ReferenceSet, simulate_sets
    from nnbc.studies.experiments import _same_inputs

    family, comp_name, seeds, duration = task
    scn = get_state("heldout_scn") or _base()
    comp = _comp(comp_name)
    ts = scn.plant.ts
    refs = {s: case_reference(family, ts, s, duration) for s in seeds}
    t = refs[seeds[0]][0]
    entries = []
    for cond, vals in CASE_CONDITIONS.items():
        env.validate(vals)
        kw = env.condition_inputs(vals, scn.plant, t).kwargs()
        entries.append((cond, kw))
    recs = []
    todo = list(range(len(entries)))
    while todo:
        batch = [i for i in todo if _same_inputs(entries[todo[0]][1], entries[i][1])]
        todo = [i for i in todo if i not in batch]
        kw = dict(entries[batch[0]][1])
        kw.pop("edges")
        sets = [ReferenceSet(refs[s][1], [s], entries[i][1]["edges"])
                for i in batch for s in seeds]
        res = simulate_sets(scn.plant, scn.lead, comp, sets, decim=DECIM, **kw)
        for j, (r,) in enumerate(res):
            cond = entries[batch[j // len(seeds)]][0]
            s = seeds[j % len(seeds)]
            m = r.metrics or {}
            # the true edges at the end of the run (a creeping null moves them), against
            # which the final estimates are judged
            ta, tb = (float(np.ravel(x)[-1]) for x in entries[batch[j // len(seeds)]][1]
                      ["edges"])
            recs.append({"family": family, "condition": cond, "compensator": comp_name,
                         "seed": s, "noisy": cond in NOISY_CONDITIONS,
                         "diverged": r.diverged, "fault": int(r.fault),
                         "fault_time": r.fault_time, "cause": r.cause,
                         "hold_error": None if r.fault else hold_error(r.t, r.ref, r.y),
                         "rms_error": m.get("rms_error"), "iae": m.get("iae"),
                         "tv_command": m.get("tv_command"),
                         "null_bias_estimate": m.get("null_bias_estimate"),
                         "edge_lower_estimate": m.get("edge_lower_estimate"),
                         "edge_upper_estimate": m.get("edge_upper_estimate"),
                         "edge_lower_identified": m.get("edge_lower_identified"),
                         "edge_upper_identified": m.get("edge_upper_identified"),
                         "true_a_end": ta, "true_b_end": tb,
                         "duration": round(len(t) * ts, 9)})
    return recs


def flight_task(task):
    """The 10-minute flight of one compensator, every seed (``robustness``'s profile and
    condition, streamed)."""
    from nnbc.parallel import get_state
    from nnbc.scenario.references import flight_profile
    from nnbc.studies.robustness import FLIGHT_CONDITION, FLIGHT_DECIM, simulate_streamed_seeds

    comp_name, seeds, duration, *real = task
    real = bool(real and real[0])
    scn = get_state("heldout_scn") or _base()
    n = int(round(duration / scn.plant.ts))
    ref, _ = flight_profile(n, scn.plant.ts, CASE_SEED0 if real else 0)
    vals = dict(FLIGHT_REAL if real else FLIGHT_CONDITION,
                temperature_ramp_end=0.75 * duration)
    res = simulate_streamed_seeds(scn.plant, scn.lead, _comp(comp_name), ref, vals, seeds,
                                  decim=FLIGHT_DECIM)
    if real:
        return [_record(r, family="flight-real", zone="thermal 20->110 degC, smooth null",
                        noise="noise3e-3+16bit", compensator=comp_name, seed=s,
                        duration=duration) for s, r in zip(seeds, res, strict=True)]
    return [_record(r, family="flight", zone="thermal 20->110 degC", noise="noise1e-3",
                    compensator=comp_name, seed=s, duration=duration)
            for s, r in zip(seeds, res, strict=True)]


def paper_task(task):
    """The paper's pulse (the tuning set) and sine experiments of one compensator."""
    from dataclasses import replace

    from nnbc.studies.experiments import run_conditions

    comp_name, seeds = task
    scn = _base()
    comp = _comp(comp_name)
    scn = replace(scn, compensators={comp_name: comp}, seeds=seeds)
    recs = []
    for ename in ("pulse", "sine"):
        cs = [(c, scn.seeds_for(comp)) for c in scn.conditions]
        for (c, ss), rs in zip(cs, run_conditions(scn, ename, comp_name, cs), strict=True):
            for s, r in zip(ss, rs, strict=True):
                recs.append(_record(r, family=f"paper-{ename}", zone=c, noise="noise0",
                                    compensator=comp_name, seed=s))
    return recs


def _call(item):
    kind, task = item
    return {"suite": run_task, "flight": flight_task, "paper": paper_task,
            "cases": case_task, "estimates": _estimate_task}[kind](task)


def _estimate_task(task):
    family, seed = task
    return family, estimate_traces(family, seed)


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
        ``{"records", "flights", "paper", "traces", "cases", "estimate_traces", "names",
        "elapsed", ...}`` (``estimate_traces``: :func:`estimate_traces` of the staircase
        and the triangle, seed 0, unless quick; the report is
        :func:`nnbc.report.heldout.write_report`, which renders only).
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
        for comp_name in names:
            for nz in NOISES:
                tasks.append(("suite", (fam, comp_name, nz, sd, dur)))
                work.append((dur or FAMILIES[fam][1]) * len(ZONES) * seeds)
    csd = [CASE_SEED0 + i for i in range(seeds)]
    for fam in CASE_FAMILIES:
        dur = CASE_QUICK[fam] if quick else None
        for comp_name in names:
            tasks.append(("cases", (fam, comp_name, csd, dur)))
            work.append((dur or CASE_FAMILIES[fam][1]) * len(CASE_CONDITIONS) * seeds)
    fdur = 60.0 if quick else 600.0
    for comp_name in FLIGHT_COMPS:
        if comp_name in names:  # every seed: the noise differs per seed
            tasks.append(("flight", (comp_name, sd, fdur)))
            work.append(fdur * seeds)
    for comp_name in CASE_FLIGHT_COMPS:
        if comp_name in names:
            tasks.append(("flight", (comp_name, csd, fdur, True)))
            work.append(fdur * seeds)
    for comp_name in names:
        tasks.append(("paper", (comp_name, seeds)))
        work.append(8.0 * 6 * seeds)  # two 8 s experiments x three conditions
    if NEW in names and not quick:  # the identifiability figures' edge estimates
        for fam in ESTIMATE_FAMILIES:
            tasks.append(("estimates", (fam, 0)))
            work.append(FAMILIES[fam][1] * len(ZONES))
    t0 = time.perf_counter()
    prog = Progress(sum(work), "heldout", enabled=not quiet, runs=len(tasks))
    recs, flights, paper, traces, cases, est = [], [], [], {}, [], {}
    with Pool(workers, _init_worker) as pool:
        for i, ((kind, _), res) in enumerate(pool.imap(_call, tasks), 1):
            if kind == "suite":
                recs += res[0]
                traces.update(res[1])
            elif kind == "flight":
                flights += res
            elif kind == "cases":
                cases += res
            elif kind == "estimates":
                est[res[0]] = res[1]
            else:
                paper += res
            prog.advance(work[i - 1], what=f"{kind} group")
    prog.done()
    order = {n: i for i, n in enumerate(names)}
    fams = list(FAMILIES)
    zones = list(ZONES)
    recs.sort(key=lambda r: (fams.index(r["family"]), zones.index(r["zone"]), r["noise"],
                             order[r["compensator"]], r["seed"]))
    flights.sort(key=lambda r: (r["family"], order[r["compensator"]], r["seed"]))
    cfams, conds = list(CASE_FAMILIES), list(CASE_CONDITIONS)
    cases.sort(key=lambda r: (cfams.index(r["family"]), conds.index(r["condition"]),
                              order[r["compensator"]], r["seed"]))
    paper.sort(key=lambda r: (r["family"], r["zone"], order[r["compensator"]], r["seed"]))
    return {"records": recs, "flights": flights, "paper": paper, "traces": traces,
            "cases": cases, "estimate_traces": est, "names": names, "seeds": seeds,
            "quick": quick,
            "elapsed": time.perf_counter() - t0, "flight_duration": fdur}


def stats(vals):
    """Mean and standard deviation of the finite values (None, None if there are none)."""
    vals = [v for v in vals if v is not None and math.isfinite(v)]
    if not vals:
        return None, None
    return float(np.mean(vals)), float(np.std(vals))


#: The families whose edge-estimate traces the identifiability figures show.
ESTIMATE_FAMILIES = ("staircase", "triangle")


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
