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

Outputs (all written atomically, the report last): ``offset_sweep.png/.csv/.json``,
``recovery.csv/.json``, ``recovery.png``, ``flight.png``, ``flight.csv/.json``,
``robustness.md``.
"""

from __future__ import annotations

import json
import math
import resource
import sys
import time
from pathlib import Path

import numpy as np

from nnbc.io import atomic_write_text
from nnbc.model import environment as env
from nnbc.sim.simulate import simulate_streamed, simulate_streamed_seeds  # noqa: F401

RECOVERY_TOL = 0.002
FLIGHT_DECIM = 10
STEP_LEVEL = 0.5
PRESSURE_STEPS = {"drop-80": 0.8, "rise-110": 1.1, "drop-50": 0.5}
PRESSURE_STEP_TIME = 3.0
RECOVERY_DURATION = 6.0


class Progress:
    def __init__(self, total: int, quiet: bool):
        self.total, self.quiet, self.i = total, quiet, 0
        self.t0 = time.perf_counter()

    def tick(self, what: str):
        self.i += 1
        if self.quiet:
            return
        el = time.perf_counter() - self.t0
        eta = el / self.i * (self.total - self.i)
        sys.stderr.write(f"\r  robustness: run {self.i}/{self.total} ({what})  {el:6.1f} s "
                         f"elapsed, ETA {eta:6.1f} s   ")
        sys.stderr.flush()

    def done(self):
        if not self.quiet and self.i:
            sys.stderr.write("\n")


def registered_compensators():
    """``(name -> Compensator, name -> reason skipped)`` for every registered compensator
    that builds with its default options."""
    from nnbc.compensators import COMPENSATORS, make_compensator

    comps, skipped = {}, {}
    for name in COMPENSATORS:
        try:
            comps[name] = make_compensator(name, {})
        except (ValueError, TypeError) as exc:
            skipped[name] = " ".join(str(exc).split())
    return comps, skipped


def base_scenario(seeds: int, conditions: dict, experiments: dict):
    from nnbc.studies.scenario import build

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
def offset_sweep(comps, seeds: int, offsets, prog: Progress):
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
                prog.tick(f"offset {off:+.3f}, {pname}, seed {seed}")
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


def pressure_recovery(comps, seeds: int, prog: Progress):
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
                    prog.tick(f"pressure {p:.0%}, {ename}, {pname}, seed {seed}")
                    if res.diverged:
                        recs.append({"diverged": True})
                        continue
                    m = recovery_metrics(res.t, res.error, PRESSURE_STEP_TIME)
                    ev = [e for e in res.meta["events"] if e["kind"] == "pressure_step"]
                    m["shift"] = ev[0]["shift"] if ev else None
                    recs.append(m)
                    if seed == 0:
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
    from nnbc.sim.signals import flight_profile

    n = int(round(duration / ts))
    ref, holds = flight_profile(n, ts, seed)
    t = np.arange(n, dtype=np.float64)
    t *= ts
    return t, ref, [(a * ts, b * ts) for a, b in holds]


FLIGHT_CONDITION = {"temperature": 20.0, "temperature_end": 110.0,
                    "temperature_ramp_start": 0.0, "noise_std": 0.001}


def flight(comps, seeds: int, duration: float, prog: Progress):
    from nnbc.studies.scenario import Condition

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
    cond = Condition("flight", extra=vals)
    _, events = cond.inputs(scn.plant, t_first, scn.noise_std, scn.u_limits)
    shift = np.broadcast_to(env.zone_shift(vals, t_log), t_log.shape)
    rows, traces = [], {}
    for pname, comp in comps.items():
        seeds = scn.seeds_for(comp)
        results = simulate_streamed_seeds(
            scn.plant, scn.lead, comp, ref, vals, seeds, decim=FLIGHT_DECIM,
            metas=[{"compensator": pname, "events": events} for _ in seeds])
        for i, seed in enumerate(seeds):
            res, results[i] = results[i], None  # free each run's traces once read
            prog.tick(f"flight {duration:g} s, {pname}, seed {seed}")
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
            if seed == 0:
                traces[pname] = (res.t, res.y, res.error, res.u)
            del res
    return rows, (t_log, ref[::FLIGHT_DECIM], shift), traces


# ------------------------------------------------------------------------ figures
def _sweep_figure(rows, order, path):
    import matplotlib.pyplot as plt

    from nnbc.report.plots import color_of, savefig

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for pname in order:
        rs = [r for r in rows if r["compensator"] == pname and r["sse"] is not None]
        if not rs:
            continue
        x = np.array([r["offset"] for r in rs])
        c = color_of(pname, order)
        for a, m in zip(ax, ("sse", "iae"), strict=True):
            y = np.array([r[m] for r in rs])
            s = np.array([r[m + "_std"] or 0.0 for r in rs])
            a.plot(x, y, "o-", color=c, label=pname)
            if np.any(s > 0):
                a.fill_between(x, y - s, y + s, color=c, alpha=0.2)
    ax[0].set_ylabel("steady-state error (mean |e|, last 10 % of plateaus)")
    ax[0].set_yscale("log")
    ax[1].set_ylabel("IAE [position s]")
    for a in ax:
        a.set_xlabel("true zone offset [command units]")
        a.axvspan(-0.0499, 0.0499, color="0.9", zorder=0)
        a.grid(True, alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.suptitle("Pulse experiment vs null-bias offset (grey: within half the zone width)")
    fig.tight_layout()
    savefig(fig, path)


def _recovery_figure(traces, order, path):
    import matplotlib.pyplot as plt

    from nnbc.report.plots import color_of, savefig

    keys = [(c, e) for c in PRESSURE_STEPS for e in ("step+", "step-")]
    fig, ax = plt.subplots(len(PRESSURE_STEPS), 2, figsize=(11, 2.6 * len(PRESSURE_STEPS)),
                           sharex=True, squeeze=False)
    for i, (cname, ename) in enumerate(keys):
        a = ax[i // 2, i % 2]
        for pname in order:
            if (pname, cname, ename) in traces:
                t, e = traces[(pname, cname, ename)]
                a.plot(t, e, color=color_of(pname, order), lw=0.9, label=pname)
        a.axvline(PRESSURE_STEP_TIME, color="k", ls=":", lw=0.8)
        a.set_xlim(PRESSURE_STEP_TIME - 1.0, RECOVERY_DURATION)
        a.set_title(f"{cname} (zone {env.K_P * (PRESSURE_STEPS[cname] - 1):+.3f}), "
                    f"{ename[-1]}{STEP_LEVEL}", fontsize=9)
        a.set_ylabel("error")
        a.grid(True, alpha=0.3)
        lim = max(0.01, max((np.max(np.abs(traces[k][1][traces[k][0] > 2.0]))
                             for k in traces if k[1:] == (cname, ename)), default=0.01))
        a.set_ylim(-1.1 * lim, 1.1 * lim)
    ax[0, 0].legend(fontsize=7)
    for a in ax[-1]:
        a.set_xlabel("time [s]")
    fig.tight_layout()
    savefig(fig, path)


def _flight_figure(base, traces, order, path):
    import matplotlib.pyplot as plt

    from nnbc.report.plots import color_of, envelope, savefig

    t, ref, shift = base
    fig, ax = plt.subplots(5, 1, figsize=(11, 12),
                           gridspec_kw={"height_ratios": [2, 2, 2, 2, 1]})
    ax[0].plot(*envelope(t, ref, 20000), "k-", lw=0.5, label="reference")
    zoom = (t >= t[-1] * 0.8) & (t <= t[-1] * 0.8 + min(30.0, 0.1 * t[-1]))
    ax[1].plot(t[zoom], ref[zoom], "k--", lw=1.0, label="reference")
    for pname in order:
        if pname not in traces:
            continue
        tt, y, e, u = traces[pname]
        c = color_of(pname, order)
        lab = pname if len(tt) == len(t) else f"{pname} (diverged at {tt[-1]:.3g} s)"
        ax[0].plot(*envelope(tt, y, 20000), color=c, lw=0.4, label=lab)
        z = zoom[: len(tt)]
        ax[1].plot(tt[z], y[z], color=c, lw=0.9)
        ax[2].plot(*envelope(tt, e, 20000), color=c, lw=0.3)
        ax[3].plot(*envelope(tt, u, 20000), color=c, lw=0.3)
    ax[4].plot(t, shift, "k-")
    # a diverged run (nn-paper) must not hide the others: limits from the reference
    lo, hi = float(np.min(ref)), float(np.max(ref))
    pad = 0.25 * (hi - lo) + 0.1
    ax[0].set_ylim(lo - pad, hi + pad)
    ax[1].set_ylim(lo - pad, hi + pad)
    ax[0].set_ylabel("position")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].set_ylabel("position (zoom)")
    ax[2].set_ylabel("error")
    ax[2].set_ylim(-0.1, 0.1)
    ax[3].set_ylabel("EHSV command u")
    ax[3].set_ylim(-4.0, 5.0)
    ax[4].set_ylabel("zone shift")
    ax[4].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.suptitle("Flight-like profile, fluid 20 -> 110 degC, LVDT noise 0.001")
    fig.tight_layout()
    savefig(fig, path)


# ------------------------------------------------------------------------- tables
def _csv(rows) -> str:
    from nnbc.report.tables import table_csv

    return table_csv(rows)


def _f(v, std=None, fmt="{:.3g}"):
    if v is None:
        return "-"
    s = fmt.format(v)
    return s + (f" ± {std:.2g}" if std else "")


def _md_sweep(rows, order):
    offs = sorted({r["offset"] for r in rows})
    out = []
    for m, label in (("sse", "steady-state error"), ("iae", "IAE")):
        out += [f"**{label}** (pulse experiment; mean ± std over seeds)", "",
                "| compensator | " + " | ".join(f"{o:+.3f}" for o in offs) + " |",
                "|---|" + "---|" * len(offs)]
        for p in order:
            cells = []
            for o in offs:
                r = next((r for r in rows if r["compensator"] == p and r["offset"] == o), None)
                cells.append("-" if r is None else
                             (_f(r[m], r[m + "_std"]) + (f" ({r['diverged']} div)"
                                                         if r["diverged"] else "")))
            out.append(f"| {p} | " + " | ".join(cells) + " |")
        out.append("")
    return out


def _md_recovery(rows):
    out = ["| compensator | pressure after | zone shift | level | |e| before | peak |e| after "
           "| |e| final | recovery time [s] |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rt = ("not recovered" if r["recovery_time"] is None and r["not_recovered"]
              else _f(r["recovery_time"], r["recovery_time_std"]))
        if r["not_recovered"] and r["recovery_time"] is not None:
            rt += f" ({r['not_recovered']} of {r['runs']} not recovered)"
        out.append(f"| {r['compensator']} | {r['pressure_after']:.0%} | {r['zone_shift']:+.3f} "
                   f"| {r['level']:+g} | {_f(r['e_pre'])} | {_f(r['peak_after'])} | "
                   f"{_f(r['e_final'])} | {rt} |")
    return out


def _md_flight(rows, order):
    out = ["| compensator | runs | diverged | IAE | RMS error | max |e| | hold error | "
           "hold error, first third | hold error, last third |",
           "|---|---|---|---|---|---|---|---|---|"]
    for p in order:
        rs = [r for r in rows if r["compensator"] == p]
        ok = [r for r in rs if not r["diverged"]]
        cells = [_f(*_stats([r[m] for r in ok])) for m in
                 ("iae", "rms_error", "max_abs_error", "hold_error", "hold_error_first_third",
                  "hold_error_last_third")]
        out.append(f"| {p} | {len(rs)} | {len(rs) - len(ok)} | " + " | ".join(cells) + " |")
    return out


# ---------------------------------------------------------------------------- main
def run(out: Path, seeds: int = 5, quick: bool = False, quiet: bool = False,
        command: str = "nnbc robustness") -> dict:
    comps, skipped = registered_compensators()
    if not comps:
        raise ValueError("robustness: no compensator builds with default options")
    order = list(comps)
    offsets = np.linspace(-0.1, 0.1, 5 if quick else 11)
    duration = 60.0 if quick else 600.0
    n_seeds = {p: len(range(seeds)) if c.stochastic else 1 for p, c in comps.items()}
    total = sum(n_seeds[p] * (len(offsets) + 2 * len(PRESSURE_STEPS) + 1) for p in comps)
    prog = Progress(total, quiet)
    t0 = time.perf_counter()
    sweep_rows, sweep_runs = offset_sweep(comps, seeds, offsets, prog)
    rec_rows, rec_traces = pressure_recovery(comps, seeds, prog)
    fl_rows, fl_base, fl_traces = flight(comps, seeds, duration, prog)
    prog.done()
    elapsed = time.perf_counter() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    out.mkdir(parents=True, exist_ok=True)
    _sweep_figure(sweep_rows, order, out / "offset_sweep.png")
    _recovery_figure(rec_traces, order, out / "recovery.png")
    _flight_figure(fl_base, fl_traces, order, out / "flight.png")
    atomic_write_text(out / "offset_sweep.csv", _csv(sweep_rows))
    atomic_write_text(out / "offset_sweep.json",
                      json.dumps({"summary": sweep_rows, "runs": sweep_runs}, indent=1) + "\n")
    atomic_write_text(out / "recovery.csv", _csv(rec_rows))
    atomic_write_text(out / "recovery.json", json.dumps(rec_rows, indent=1) + "\n")
    atomic_write_text(out / "flight.csv", _csv(fl_rows))
    atomic_write_text(out / "flight.json", json.dumps(fl_rows, indent=1) + "\n")
    md = ["# nnbc robustness study", "",
          f"Command: `{command}`; {prog.i} runs in {elapsed:.1f} s, peak memory "
          f"{peak_mb:.0f} MB. Compensators: {', '.join(order)} "
          f"(stochastic ones over {seeds} seeds)."
          + (" Skipped (do not build with default options): "
             + "; ".join(f"{k}: {v}" for k, v in skipped.items()) if skipped else ""), "",
          f"Models (docs/robustness.md): K_T = {env.K_T:.4g} per K "
          f"(2.5 % of rated per 55 K), K_P = {env.K_P:.4g} per unit relative supply "
          f"pressure (2 % per 20 %), rated current = {env.U_RATED:g} command unit, "
          f"T_REF = {env.T_REF:g} degC.", "",
          "## 1. Steady-state error and IAE against the null-bias offset", "",
          "![offset sweep](offset_sweep.png)", ""] + _md_sweep(sweep_rows, order) + [
          "## 2. Recovery after a supply-pressure step", "",
          f"Position step to ±{STEP_LEVEL} at 0.5 s, pressure step at "
          f"{PRESSURE_STEP_TIME:g} s; recovery: time until |e| <= |e| before + "
          f"{RECOVERY_TOL:g} for good (0: never left that band).", "",
          "![recovery](recovery.png)", ""] + _md_recovery(rec_rows) + [
          "", f"## 3. Flight-like profile ({duration:g} s, "
          f"{int(round(duration / 1e-4)):,} samples per run)", "",
          f"Fluid 20 -> 110 degC over the first 75 % (zone shift "
          f"{float(fl_base[2][0]):+.3f} -> {float(fl_base[2][-1]):+.3f}), LVDT noise "
          f"0.001; logs every {FLIGHT_DECIM}th sample; hold error = mean |e| over the last "
          "20 % of each hold.", "", "![flight](flight.png)", ""] + _md_flight(fl_rows, order)
    atomic_write_text(out / "robustness.md", "\n".join(md) + "\n")
    return {"sweep": sweep_rows, "recovery": rec_rows, "flight": fl_rows,
            "elapsed": elapsed, "peak_mb": peak_mb, "runs": prog.i}


def cmd_robustness(args) -> int:
    if args.seeds < 1:
        raise ValueError(f"--seeds: must be at least 1, got {args.seeds}")
    out = Path(args.out)
    cmd = "nnbc robustness" + (" --quick" if args.quick else "") + f" --seeds {args.seeds}"
    res = run(out, seeds=args.seeds, quick=args.quick, quiet=args.quiet, command=cmd)
    print(f"{res['runs']} runs in {res['elapsed']:.1f} s; results in {out}/ "
          "(robustness.md, offset_sweep/recovery/flight .png .csv .json)")
    return 0


def add_parser(sub) -> None:
    r = sub.add_parser("robustness", help="drift, recovery and flight-profile studies",
                       description="Steady-state error and IAE against the null-bias offset, "
                                   "recovery after a supply-pressure step and a 10-minute "
                                   "flight-like profile with thermal drift, for every "
                                   "registered compensator; writes robustness.md, figures "
                                   "and CSV/JSON tables.")
    r.add_argument("--out", default="nnbc-results/robustness",
                   help="output folder (default: %(default)s)")
    r.add_argument("--seeds", type=int, default=5,
                   help="seeds for the stochastic compensators (default %(default)s)")
    r.add_argument("--quick", action="store_true",
                   help="5 offsets and a 60 s flight instead of 11 and 600 s")
    r.add_argument("--quiet", action="store_true", help="no progress line")
    r.set_defaults(func=cmd_robustness)
