"""``nnbc robustness``: which compensator survives null-bias drift (docs/robustness.md).

Three studies, for every registered compensator (``compensators.COMPENSATORS``, built with
default options; the stochastic ones over ``--seeds`` seeds through
:meth:`Scenario.seeds_for`):

1. **offset sweep**: the paper's pulse experiment with the true zone shifted by offsets
   from -0.1 to +0.1 (the identified zone width is 0.0998): steady-state error (mean |e|
   over the last 10 % of each plateau) and IAE, one figure and one table;
2. **pressure-step recovery**: a +-0.5 position step held while the supply pressure steps
   from 100 % to 80 %, 110 % and 50 % of nominal; the recovery time is the time from the
   pressure step until ``|e| <= |e_pre| + RECOVERY_TOL`` for good (``e_pre`` the mean
   error just before the step; 0 if the error never left that band; none if it is still
   outside at the end);
3. **flight profile**: 10 minutes (6 million samples) of mixed pulses, sines and holds while
   the fluid warms from 20 to 110 degC, with LVDT noise; logged every ``FLIGHT_DECIM``-th
   sample (the integral metrics are exact under decimation).

This module computes (:func:`compute` returns rows and traces); the files
(``offset_sweep.png/.csv/.json``, ``recovery.csv/.json``, ``recovery.png``, ``flight.png``,
``flight.csv/.json``, ``robustness.md``) are written by :mod:`nnbc.report.robustness`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from nnbc.model import environment as env
from nnbc.sim.simulate import simulate_streamed, simulate_streamed_seeds  # noqa: F401

#: The seed whose traces the recovery and flight figures draw (deterministic compensators
#: run only this one).
TRACE_SEED = 0

RECOVERY_TOL = 0.002
FLIGHT_DECIM = 10
STEP_LEVEL = 0.5
PRESSURE_STEPS = {"drop-80": 0.8, "rise-110": 1.1, "drop-50": 0.5}
PRESSURE_STEP_TIME = 3.0
RECOVERY_DURATION = 6.0


def _peak_mb() -> float:
    """Peak resident memory of this process [MB] (where the platform reports it)."""
    try:
        import resource  # POSIX only: the command line must start on Windows too
    except ImportError:
        return float("nan")
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def registered_compensators():
    """``(name -> Compensator, name -> reason skipped)`` for every registered compensator
    that builds with its default options."""
    from nnbc.compensators import COMPENSATORS, make_compensator

    comps, skipped = {}, {}
    for name in COMPENSATORS:  # the registry's order: the reports' (compensators.BUILT_IN)
        try:
            comps[name] = make_compensator(name, {})
        except (ValueError, TypeError) as exc:
            skipped[name] = " ".join(str(exc).split())
    return comps, skipped


def base_scenario(seeds: int, conditions: dict, experiments: dict):
    """The study's scenario: the paper's plant and lead with these conditions and
    experiments."""
    from nnbc.scenario.spec import build

    return build({"name": "robustness", "simulation": {"seeds": int(seeds)},
                  "conditions": conditions, "experiments": experiments,
                  "compensators": {"constant-bias": {}}},
                 source="<robustness study>")


def _run_conditions(scn, comps, ename, pname, cond_seeds, decim=1):
    """The runs of ``scn`` with compensator ``comps[pname]`` (it need not be in the
    scenario's own table) for each ``(condition, seeds)``: one list per entry
    (:func:`experiments.run_conditions`: conditions that differ only in the zone edges
    share lanes)."""
    from dataclasses import replace

    from nnbc.studies.experiments import run_conditions

    scn2 = replace(scn, compensators={pname: comps[pname]})
    return run_conditions(scn2, ename, pname, cond_seeds, decim=decim)


def _stats(vals):
    vals = [v for v in vals if v is not None and math.isfinite(v)]
    if not vals:
        return None, None
    return float(np.mean(vals)), float(np.std(vals))


# ------------------------------------------------------------------ 1. offset sweep
def offset_sweep(comps, seeds: int, offsets, prog):
    """Steady-state error and IAE on the pulse against the null-bias offset, for each
    compensator and seed."""
    conds = {f"offset{i}": {"offset": float(o)} for i, o in enumerate(offsets)}
    scn = base_scenario(seeds, conds, {"pulse": {"kind": "pulse"}})
    runs, rows = [], []
    for pname, comp in comps.items():
        seeds = scn.seeds_for(comp)
        # every offset and seed of a compensator in one call (NN: in lanes)
        grouped = _run_conditions(scn, comps, "pulse", pname,
                                  [(f"offset{i}", seeds) for i in range(len(offsets))])
        for i, off in enumerate(offsets):
            recs = []
            for seed, res in zip(seeds, grouped[i], strict=True):
                prog.advance(80_000, what=f"offset {off:+.3f}, {pname}")
                rec = {"compensator": pname, "offset": float(off), "seed": seed,
                       "diverged": res.diverged, "cause": res.cause,
                       "sse": res.metrics.get("sse_mean"), "iae": res.metrics.get("iae"),
                       "sse_pos": res.metrics.get("sse_pos"),
                       "sse_neg": res.metrics.get("sse_neg")}
                recs.append(rec)
            runs += recs
            ok = [r for r in recs if not r["diverged"]]
            row = {"compensator": pname, "offset": float(off), "runs": len(recs),
                   "diverged": len(recs) - len(ok)}
            for m in ("sse", "iae"):
                row[m], row[m + "_std"] = _stats([r[m] for r in ok])
            rows.append(row)
    return rows, runs


# -------------------------------------------------------------- 2. pressure recovery
def recovery_metrics(t, err, t_step, tol=RECOVERY_TOL, pre_window=0.2):
    """Pre-step error, peak disturbance, final error and recovery time (see module doc)."""
    pre = (t >= t_step - pre_window) & (t < t_step)
    e_pre = float(np.mean(np.abs(err[pre]))) if np.any(pre) else 0.0
    post = t >= t_step
    ep = np.abs(err[post])
    band = e_pre + tol
    outside = np.flatnonzero(ep > band)
    if len(outside) == 0:
        rec = 0.0
    elif outside[-1] == len(ep) - 1:
        rec = None
    else:
        rec = float(t[post][outside[-1] + 1] - t_step)
    tail = t >= t[-1] - 0.5
    return {"e_pre": e_pre, "peak_after": float(ep.max()) if len(ep) else None,
            "e_final": float(np.mean(np.abs(err[tail]))), "recovery_time": rec}


def pressure_recovery(comps, seeds: int, prog):
    """Recovery after a supply-pressure step under a held step reference, for each
    compensator and seed."""
    conds = {name: {"pressure": 1.0, "pressure_step": p, "pressure_step_time":
                    PRESSURE_STEP_TIME} for name, p in PRESSURE_STEPS.items()}
    exps = {f"step{sgn}": {"kind": "step", "amplitude": STEP_LEVEL * (1 if sgn == "+" else -1),
                           "start": 0.5, "duration": RECOVERY_DURATION} for sgn in "+-"}
    scn = base_scenario(seeds, conds, exps)
    rows, traces = [], {}
    for pname, comp in comps.items():
        seeds = scn.seeds_for(comp)
        # every pressure condition and seed of a compensator and step in one call
        grouped = {ename: dict(zip(PRESSURE_STEPS, _run_conditions(
            scn, comps, ename, pname, [(c, seeds) for c in PRESSURE_STEPS]), strict=True))
            for ename in exps}
        for cname, p in PRESSURE_STEPS.items():
            for ename in exps:
                recs = []
                for seed, res in zip(seeds, grouped[ename][cname], strict=True):
                    prog.advance(RECOVERY_DURATION / 1e-4, what=f"pressure {p:.0%}, {pname}")
                    if res.diverged:
                        recs.append({"diverged": True})
                        continue
                    m = recovery_metrics(res.t, res.error, PRESSURE_STEP_TIME)
                    ev = [e for e in res.meta["events"] if e["kind"] == "pressure_step"]
                    m["shift"] = ev[0]["shift"] if ev else None
                    recs.append(m)
                    if seed == TRACE_SEED:
                        traces[(pname, cname, ename)] = (res.t, res.error)
                ok = [r for r in recs if not r.get("diverged")]
                row = {"compensator": pname, "condition": cname, "pressure_after": p,
                       "zone_shift": env.K_P * (p - 1.0), "reference": ename,
                       "level": exps[ename]["amplitude"], "runs": len(recs),
                       "diverged": len(recs) - len(ok)}
                for k in ("e_pre", "peak_after", "e_final"):
                    row[k], _ = _stats([r[k] for r in ok])
                rts = [r["recovery_time"] for r in ok]
                row["not_recovered"] = sum(r is None for r in rts)
                row["recovery_time"], row["recovery_time_std"] = _stats(rts)
                rows.append(row)
    return rows, traces


# -------------------------------------------------------------------- 3. flight profile
def flight_reference(duration: float, ts: float, seed: int = 0):
    """A flight-like position reference: blocks of holds, pulses and sines with amplitudes
    and timings drawn from a fixed-seed generator (the same profile for every run).
    Returns ``(t, ref, holds)``; ``holds`` are ``(t0, t1)`` of the constant segments."""
    from nnbc.scenario.references import flight_profile

    n = int(round(duration / ts))
    ref, holds = flight_profile(n, ts, seed)
    t = np.arange(n, dtype=np.float64)
    t *= ts
    return t, ref, [(a * ts, b * ts) for a, b in holds]


FLIGHT_CONDITION = {"temperature": 20.0, "temperature_end": 110.0,
                    "temperature_ramp_start": 0.0, "noise_std": 0.001}


def flight(comps, seeds: int, duration: float, prog):
    """A flight-like profile of ``duration`` s with thermal drift, for each compensator and
    seed."""
    from nnbc.scenario.conditions import Condition

    scn = base_scenario(seeds, {"flight": FLIGHT_CONDITION}, {"pulse": {"kind": "pulse"}})
    t, ref, holds = flight_reference(duration, scn.plant.ts)
    t_log = t[::FLIGHT_DECIM].copy()
    t_first = t[:2].copy()
    del t  # keep memory modest: the loop needs the reference only
    ymin = scn.plant.output_turning_point()
    if math.isfinite(ymin) and ref.min() <= ymin:  # pragma: no cover - by construction
        raise ValueError(f"flight profile: reference {ref.min():.3f} beyond y = {ymin:.3f}")
    vals = dict(FLIGHT_CONDITION, temperature_ramp_end=0.75 * duration)
    env.validate(vals)
    cond = Condition("flight", **vals)
    events = cond.inputs(scn.plant, t_first, scn.noise_std, scn.u_limits).events
    shift = np.broadcast_to(env.zone_shift(vals, t_log), t_log.shape)
    rows, traces = [], {}
    for pname, comp in comps.items():
        seeds = scn.seeds_for(comp)
        results = simulate_streamed_seeds(
            scn.plant, scn.lead, comp, ref, vals, seeds, decim=FLIGHT_DECIM,
            metas=[{"compensator": pname, "events": events} for _ in seeds])
        for i, seed in enumerate(seeds):
            res, results[i] = results[i], None  # free each run's traces once read
            prog.advance(duration / 1e-4, what=f"flight {duration:g} s, {pname}")
            row = {"compensator": pname, "seed": seed, "diverged": res.diverged,
                   "cause": res.cause, "fault_time": res.fault_time}
            for m in ("iae", "rms_error", "max_abs_error", "tv_command"):
                row[m] = res.metrics.get(m)
            # hold error: mean |e| over the last 20 % of each hold (decimated logs)
            err = np.abs(res.error)
            tl = res.t
            ends = []
            for h0, h1 in holds:
                lo = h1 - 0.2 * (h1 - h0)
                sel = (tl >= lo) & (tl < h1)
                if np.any(sel):
                    ends.append((h1, float(np.mean(err[sel]))))
            early = [v for h1, v in ends if h1 <= duration / 3]
            late = [v for h1, v in ends if h1 > 2 * duration / 3]
            row["hold_error"] = float(np.mean([v for _, v in ends])) if ends else None
            row["hold_error_first_third"] = float(np.mean(early)) if early else None
            row["hold_error_last_third"] = float(np.mean(late)) if late else None
            rows.append(row)
            if seed == TRACE_SEED:
                traces[pname] = (res.t, res.y, res.error, res.u)
            del res
    return rows, (t_log, ref[::FLIGHT_DECIM], shift), traces


# ---------------------------------------------------------------------------- main
def estimate(comps, seeds: int, quick: bool) -> dict:
    """Runs, samples, time and memory of the study (before anything is allocated)."""
    from nnbc.scenario import budget

    n_off = 5 if quick else 11
    duration = 60.0 if quick else 600.0
    ts = 1e-4
    runs = samples = seconds = 0.0
    mem = 0.0
    for c in comps.values():
        k = seeds if c.stochastic else 1
        per = {"sweep": (n_off * k, 8.0), "recovery": (2 * len(PRESSURE_STEPS) * k,
                                                        RECOVERY_DURATION),
               "flight": (k, duration)}
        for name, (m, dur) in per.items():
            n = dur / ts
            runs += m
            samples += m * n
            seconds += m * n * budget._ns(c)
            decim = FLIGHT_DECIM if name == "flight" else 1
            lanes = m if name != "recovery" else len(PRESSURE_STEPS) * k
            mem = max(mem, n * budget.INPUT_BYTES * 2 + lanes * n / decim * budget.LOG_BYTES)
    return {"runs": int(runs), "samples": samples, "seconds": seconds,
            "bytes": budget.BASE_BYTES + mem}


def compute(seeds: int = 5, quick: bool = False, progress=None) -> dict:
    """Run the three studies; returns their rows and the traces the figures need
    (``sweep``, ``sweep_runs``, ``recovery``, ``recovery_traces``, ``flight``,
    ``flight_base``, ``flight_traces``, ``order``, ``skipped``, ``offsets``,
    ``duration``, ``elapsed``, ``peak_mb``, ``runs``).  ``progress``: a
    :class:`~nnbc.progress.Progress` (or None)."""
    from nnbc.progress import Progress

    comps, skipped = registered_compensators()
    if not comps:
        raise ValueError("robustness: no compensator builds with default options")
    order = list(comps)
    offsets = np.linspace(-0.1, 0.1, 5 if quick else 11)
    duration = 60.0 if quick else 600.0
    est = estimate(comps, seeds, quick)
    prog = progress or Progress(est["samples"], "robustness", enabled=False,
                                runs=est["runs"])
    t0 = time.perf_counter()
    sweep_rows, sweep_runs = offset_sweep(comps, seeds, offsets, prog)
    rec_rows, rec_traces = pressure_recovery(comps, seeds, prog)
    fl_rows, fl_base, fl_traces = flight(comps, seeds, duration, prog)
    prog.done()
    elapsed = time.perf_counter() - t0
    peak_mb = _peak_mb()
    return {"sweep": sweep_rows, "sweep_runs": sweep_runs, "recovery": rec_rows,
            "recovery_traces": rec_traces, "flight": fl_rows, "flight_base": fl_base,
            "flight_traces": fl_traces, "order": order, "skipped": skipped,
            "offsets": offsets, "duration": duration, "seeds": seeds,
            "elapsed": elapsed, "peak_mb": peak_mb, "runs": prog.i}
