"""Files of ``nnbc robustness``: figures, markdown and the CSV/JSON tables of the rows that
:func:`nnbc.studies.robustness.compute` returns (docs/robustness.md).

Outputs: ``offset_sweep.png/.csv/.json``, ``recovery.png/.csv/.json``,
``flight.png/.csv/.json``, ``robustness.md`` (every file atomic; the command wraps them
in an output transaction, :class:`nnbc.fileio.OutputTransaction`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nnbc.fileio import atomic_write_text, to_json
from nnbc.model import environment as env
from nnbc.report.plots import (
    POS,
    REF_STYLE,
    TIME,
    color_of,
    envelope,
    new_figure,
    savefig,
)
from nnbc.report.tables import md_table, table_csv
from nnbc.studies.robustness import (
    FLIGHT_DECIM,
    PRESSURE_STEP_TIME,
    PRESSURE_STEPS,
    RECOVERY_DURATION,
    RECOVERY_TOL,
    STEP_LEVEL,
    TRACE_SEED,
    _stats,
)

ZONE = "true zone offset [command units]"
LVDT = "LVDT units"
CMD_UNITS = "command units"


# ------------------------------------------------------------------------ figures
def _abs_band(t, e, n: int):
    """``(t_mid, median, max)`` of ``|e|`` in ``n`` equal buckets: the median shows the
    hold error, the maximum the transients (a signed min/max band at a fixed range hid
    both: the pulses' transients of about 1 were clipped in 26-89 % of the buckets)."""
    a = np.abs(np.asarray(e))
    n = max(1, min(n, len(a)))
    k = (len(a) // n) * n
    ab = a[:k].reshape(n, -1)
    tb = np.asarray(t)[:k].reshape(n, -1)
    return tb.mean(axis=1), np.median(ab, axis=1), ab.max(axis=1)


def _abs_range(errors) -> tuple[float, float]:
    """The shared log range of the flight's |error| panels: from a decade below the
    smallest bucket median (at least 1e-5) to above the largest |error|, so that no
    band is clipped at the top (below the floor, a median is drawn at the floor)."""
    peaks = [float(np.max(np.abs(e))) for e in errors if len(e)]
    meds = [float(np.min(_abs_band(np.arange(len(e)), e, 800)[1])) for e in errors if len(e)]
    top = 1.5 * max([p for p in peaks if np.isfinite(p)], default=1.0)
    pos = [m for m in meds if m > 0]
    floor = max(1e-5, 0.5 * min(pos, default=1e-5))
    return min(floor, top / 10), top


def sweep_figure(rows, order, path=None):
    """Steady-state error (log axis) and IAE against the zone offset, one line per
    compensator (mean, band of +-1 std over seeds); legend below the axes."""
    fig = new_figure(figsize=(12, 5.2))
    ax = fig.subplots(1, 2)
    for pname in order:
        rs = [r for r in rows if r["compensator"] == pname and r["sse"] is not None]
        if not rs:
            continue
        x = np.array([r["offset"] for r in rs])
        c = color_of(pname, order)
        for a, m in zip(ax, ("sse", "iae"), strict=True):
            y = np.array([r[m] for r in rs])
            s = np.array([r[m + "_std"] or 0.0 for r in rs])
            a.plot(x, y, "o-", color=c, ms=3, label=pname)
            if np.any(s > 0):
                a.fill_between(x, np.maximum(y - s, y * 0.05) if m == "sse" else y - s,
                               y + s, color=c, alpha=0.15, lw=0)
    ax[0].set_ylabel("steady-state error [LVDT units]\n(mean |e|, last 10 % of plateaus)")
    ax[0].set_yscale("log")
    ax[1].set_ylabel("IAE [LVDT units · s]")
    for a in ax:
        a.set_xlabel(ZONE)
        a.axvspan(-0.0499, 0.0499, color="0.92", zorder=0)
        a.grid(True, which="both", alpha=0.3)
    fig.legend(*ax[0].get_legend_handles_labels(), loc="outside lower center", ncols=6,
               fontsize=8)
    fig.suptitle("Pulse experiment against the null-bias offset (grey: within half the "
                 "zone width)", fontsize=10)
    if path is not None:
        savefig(fig, path)
    return fig


def recovery_figure(traces, order, path=None):
    """Error after each pressure step (one panel per step and sign), on the scale of
    the disturbance; legend below.  The traces are those of seed
    :data:`~nnbc.studies.robustness.TRACE_SEED` (the title says so); a compensator whose
    run of that seed diverged is not drawn (the table counts it)."""
    keys = [(c, e) for c in PRESSURE_STEPS for e in ("step+", "step-")]
    fig = new_figure(figsize=(12, 2.8 * len(PRESSURE_STEPS) + 1.0))
    ax = fig.subplots(len(PRESSURE_STEPS), 2, sharex=True, squeeze=False)
    for i, (cname, ename) in enumerate(keys):
        a = ax[i // 2, i % 2]
        for pname in order:
            if (pname, cname, ename) in traces:
                t, e = traces[(pname, cname, ename)]
                a.plot(*envelope(t, e), color=color_of(pname, order), lw=0.9, label=pname)
        a.axvline(PRESSURE_STEP_TIME, color="k", ls=":", lw=0.8)
        a.set_xlim(PRESSURE_STEP_TIME - 1.0, RECOVERY_DURATION)
        a.set_title(f"supply pressure {PRESSURE_STEPS[cname]:.0%} of nominal at "
                    f"{PRESSURE_STEP_TIME:g} s, step to {ename[-1]}{STEP_LEVEL}\n(zone shift "
                    f"{env.K_P * (PRESSURE_STEPS[cname] - 1):+.3f} {CMD_UNITS})", fontsize=9)
        a.set_ylabel("error e [LVDT units]")
        a.grid(True, alpha=0.3)
        lim = max(0.01, max((np.max(np.abs(traces[k][1][traces[k][0] > 2.0]))
                             for k in traces if k[1:] == (cname, ename)), default=0.01))
        a.set_ylim(-1.1 * lim, 1.1 * lim)
    for a in ax[-1]:
        a.set_xlabel(TIME)
    handles, labels = {}, {}
    for a in ax.ravel():
        for h, lab in zip(*a.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
            labels[lab] = lab
    fig.legend(list(handles.values()), list(labels), loc="outside lower center", ncols=6,
               fontsize=8)
    fig.suptitle(f"Error after a supply-pressure step: seed {TRACE_SEED} of the stochastic "
                 "compensators (the table: all seeds); a run that diverged is not drawn",
                 fontsize=10)
    if path is not None:
        savefig(fig, path)
    return fig


def flight_figure(base, traces, order, path=None):
    """Small multiples, one row per compensator: the error envelope (min/max per
    bucket) over the whole flight, and a 20 s zoom of position against the reference
    late in the flight; a top row with the reference and the zone shift."""
    t, ref, shift = base
    names = [p for p in order if p in traces]
    n = len(names)
    fig = new_figure(figsize=(13, 1.35 * n + 2.6))
    gs = fig.add_gridspec(n + 1, 2, width_ratios=[2.2, 1], height_ratios=[1.6] + [1] * n)
    top = fig.add_subplot(gs[0, 0])
    top.plot(*envelope(t, ref, 4000), "k-", lw=0.4)
    top.set_ylabel("reference\n[LVDT units]", fontsize=8)
    top.set_title(f"Flight-like profile: fluid 20 -> 110 degC, LVDT noise 0.001 {LVDT}; "
                  f"seed {TRACE_SEED} of the stochastic compensators", fontsize=10)
    tw = top.twinx()
    tw.plot(t, shift, color="tab:orange", lw=1.2)
    tw.set_ylabel("zone shift\n[command units]", color="tab:orange", fontsize=8)
    t_end = float(t[-1])
    z0 = 0.8 * t_end
    z1 = z0 + min(20.0, 0.1 * t_end)
    zoom = (t >= z0) & (t <= z1)
    topz = fig.add_subplot(gs[0, 1])
    topz.plot(t[zoom], ref[zoom], lw=0.8, **REF_STYLE)
    topz.set_title(f"zoom {z0:.0f}-{z1:.0f} s", fontsize=9)
    lo, hi = float(np.min(ref)), float(np.max(ref))
    pad = 0.15 * (hi - lo) + 0.05
    floor, ceil = _abs_range([traces[p][2] for p in names])
    first = None
    for i, pname in enumerate(names):
        tt, y, e, _u = traces[pname]
        c = color_of(pname, order)
        a = fig.add_subplot(gs[i + 1, 0], sharex=top if first is None else first)
        first = first or a
        tm, emed, emax = _abs_band(tt, e, 800)
        a.fill_between(tm, np.maximum(emed, floor), np.maximum(emax, floor), color=c, lw=0,
                       alpha=0.3)
        a.semilogy(tm, np.maximum(emed, floor), color=c, lw=0.9)
        a.set_ylim(floor, ceil)
        a.set_yticks([v for v in (1e-4, 1e-3, 1e-2, 1e-1, 1.0) if floor <= v <= ceil])
        a.tick_params(labelsize=7)
        div = "" if len(tt) == len(t) else f" (diverged at {tt[-1]:.3g} s)"
        a.text(0.005, 0.92, pname + div, transform=a.transAxes, fontsize=8, va="top",
               bbox={"fc": "white", "ec": "none", "alpha": 0.8, "pad": 1})
        az = fig.add_subplot(gs[i + 1, 1], sharex=topz)
        zz = zoom[: len(tt)]
        if np.any(zz):
            az.plot(tt[zz], ref[: len(tt)][zz], lw=0.7, **REF_STYLE)
            az.plot(tt[zz], y[zz], color=c, lw=0.9)
        else:  # the run ended (diverged) before the zoom window
            az.text(0.5, 0.5, f"{pname}: diverged at {tt[-1]:.3g} s, before this window",
                    transform=az.transAxes, ha="center", va="center", fontsize=8,
                    color="0.3")
        az.set_ylim(lo - pad, hi + pad)
        az.tick_params(labelsize=7)
        if i < n - 1:
            a.tick_params(labelbottom=False)
            az.tick_params(labelbottom=False)
    top.tick_params(labelbottom=False)
    topz.tick_params(labelbottom=False)
    if first is not None:
        first.figure.axes[-2].set_xlabel(TIME)
        first.figure.axes[-1].set_xlabel(TIME)
    fig.supylabel(f"left: |error| [{LVDT}], log scale (line: median, band: median to maximum "
                  f"of each {t_end / 800:.2g} s bucket);   right: {POS}, dashed: reference",
                  fontsize=8)
    if path is not None:
        savefig(fig, path)
    return fig


# ------------------------------------------------------------------------- tables
def _f(v, std=None, fmt="{:.3g}"):
    if v is None or not np.isfinite(v):
        return "-"
    s = fmt.format(v)
    return s + (f" ± {std:.2g}" if std else "")


def md_sweep(rows, order) -> list[str]:
    """Markdown tables of the offset sweep: steady-state error and IAE per compensator and
    offset."""
    offs = sorted({r["offset"] for r in rows})
    out = []
    for m, label in (("sse", "steady-state error [LVDT units]"), ("iae", "IAE [LVDT units · s]")):
        body = []
        for p in order:
            cells = [p]
            for o in offs:
                r = next((r for r in rows if r["compensator"] == p and r["offset"] == o), None)
                cells.append("-" if r is None else
                             (_f(r[m], r[m + "_std"]) + (f" ({r['diverged']} diverged)"
                                                         if r["diverged"] else "")))
            body.append(cells)
        out += [f"**{label}** (pulse experiment; mean ± std over seeds; columns: true zone "
                "offset [command units])", "",
                *md_table(["compensator"] + [f"{o:+.3f}" for o in offs], body), ""]
    return out


def md_recovery(rows) -> list[str]:
    """Markdown table of the pressure-step recovery per compensator and step."""
    head = ["compensator", "pressure after", f"zone shift [{CMD_UNITS}]", "level", "|e| before",
            "peak |e| after", "|e| final", "recovery time [s]", "not recovered"]
    body = []
    for r in rows:
        rt = _f(r["recovery_time"], r["recovery_time_std"])
        body.append([r["compensator"], f"{r['pressure_after']:.0%}", f"{r['zone_shift']:+.3f}",
                     f"{r['level']:+g}", _f(r["e_pre"]), _f(r["peak_after"]),
                     _f(r["e_final"]), rt, f"{r['not_recovered']} of {r['runs'] - r['diverged']}"
                     + (f" ({r['diverged']} diverged)" if r["diverged"] else "")])
    return md_table(head, body)


#: Columns of the flight table after runs and diverged: (row key, header).
FLIGHT_COLUMNS = (("iae", f"IAE [{LVDT} · s]"), ("rms_error", f"RMS error [{LVDT}]"),
                  ("max_abs_error", f"max |e| [{LVDT}]"), ("hold_error", f"hold error [{LVDT}]"),
                  ("hold_error_first_third", f"hold error, first third [{LVDT}]"),
                  ("hold_error_last_third", f"hold error, last third [{LVDT}]"))


def md_flight(rows, order, duration: float | None = None) -> list[str]:
    """The flight table, then a note for what it leaves out: a hold-error column that no
    run that did not diverge has a value for (no hold of the profile ends in that third)
    is dropped and named, and a compensator whose every flight diverged is named with
    the times and causes (its row is all '-')."""
    ok_rows = [r for r in rows if not r["diverged"]]
    dropped = [(k, h) for k, h in FLIGHT_COLUMNS if k.startswith("hold_error_") and ok_rows
               and all(r.get(k) is None for r in ok_rows)]
    cols = [(k, h) for k, h in FLIGHT_COLUMNS if (k, h) not in dropped]
    head = ["compensator", "runs", "diverged"] + [h for _, h in cols]
    body, lost = [], []
    for p in order:
        rs = [r for r in rows if r["compensator"] == p]
        ok = [r for r in rs if not r["diverged"]]
        cells = [_f(*_stats([r[k] for r in ok])) for k, _ in cols]
        body.append([p, len(rs), len(rs) - len(ok)] + cells)
        if rs and not ok:
            lost.append((p, rs))
    out = md_table(head, body)
    notes = []
    spans = {"hold_error_first_third": ("first third", 0.0, 1 / 3),
             "hold_error_last_third": ("last third", 2 / 3, 1.0)}
    for k, h in dropped:
        which, a, b = spans[k]
        span = f" ({a * duration:g}-{b * duration:g} s)" if duration else ""
        notes.append(f"No '{h.split(' [')[0]}' column: no hold of the profile ends in the "
                     f"{which} of the flight{span}, so no run has that value.")
    for p, rs in lost:
        times = [r["fault_time"] for r in rs if r.get("fault_time") is not None]
        causes = sorted({r["cause"] for r in rs if r.get("cause")})
        when = (f" between {min(times):.3g} s and {max(times):.3g} s" if len(times) > 1
                else f" at {times[0]:.3g} s" if times else "")
        notes.append(f"**{p}**: every flight ({len(rs)} of {len(rs)}) diverged{when}"
                     + (f" ({'; '.join(causes)})" if causes else "")
                     + "; its row has no metrics (they are of the runs that did not "
                       "diverge).")
    if notes:
        out += [""] + [f"- {n}" for n in notes]
    return out


# ------------------------------------------------------------------------ writing
def write_outputs(res: dict, out, command: str = "nnbc robustness") -> list[Path]:
    """Write every file of the study into ``out`` (figures first, the report last);
    returns the paths.  The CSV/JSON tables are the rows as computed."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    order, seeds, duration = res["order"], res["seeds"], res["duration"]
    sweep_figure(res["sweep"], order, out / "offset_sweep.png")
    recovery_figure(res["recovery_traces"], order, out / "recovery.png")
    flight_figure(res["flight_base"], res["flight_traces"], order, out / "flight.png")
    atomic_write_text(out / "offset_sweep.csv", table_csv(res["sweep"]))
    atomic_write_text(out / "offset_sweep.json",
                      to_json({"summary": res["sweep"], "runs": res["sweep_runs"]},
                                 indent=1) + "\n")
    atomic_write_text(out / "recovery.csv", table_csv(res["recovery"]))
    atomic_write_text(out / "recovery.json", to_json(res["recovery"], indent=1) + "\n")
    atomic_write_text(out / "flight.csv", table_csv(res["flight"]))
    atomic_write_text(out / "flight.json", to_json(res["flight"], indent=1) + "\n")
    skipped = res["skipped"]
    fl_base = res["flight_base"]
    md = ["# nnbc robustness study", "",
          f"Command: `{command}`; {res['runs']} runs in {res['elapsed']:.1f} s, peak memory "
          f"{res['peak_mb']:.0f} MB. Compensators: {', '.join(order)} "
          f"(stochastic ones over {seeds} seeds)."
          + (" Skipped (do not build with default options): "
             + "; ".join(f"{k}: {v}" for k, v in skipped.items()) if skipped else ""), "",
          f"Models (docs/robustness.md): K_T = {env.K_T:.4g} per K "
          f"(2.5 % of rated per 55 K), K_P = {env.K_P:.4g} per unit relative supply "
          f"pressure (2 % per 20 %), rated current = {env.U_RATED:g} command unit, "
          f"T_REF = {env.T_REF:g} degC. Positions and errors in LVDT units, zone offsets "
          "in command units (the model is normalised, docs/model.md).", "",
          "## 1. Steady-state error and IAE against the null-bias offset", "",
          "![offset sweep](offset_sweep.png)", ""] + md_sweep(res["sweep"], order) + [
          "## 2. Recovery after a supply-pressure step", "",
          f"Position step to ±{STEP_LEVEL} at 0.5 s, pressure step at "
          f"{PRESSURE_STEP_TIME:g} s; recovery time: mean over the runs that recovered of the "
          f"time until |e| <= |e| before + {RECOVERY_TOL:g} for good (0: never left that "
          "band); *not recovered*: runs still outside the band at the end, of the runs "
          "that did not diverge.", "",
          "![recovery](recovery.png)", ""] + md_recovery(res["recovery"]) + [
          "", f"## 3. Flight-like profile ({duration:g} s, "
          f"{int(round(duration / 1e-4)):,} samples per run)", "",
          f"Fluid 20 -> 110 degC over the first 75 % (zone shift "
          f"{float(fl_base[2][0]):+.3f} -> {float(fl_base[2][-1]):+.3f}), LVDT noise "
          f"0.001; logs every {FLIGHT_DECIM}th sample; hold error = mean |e| over the last "
          "20 % of each hold.", "", "![flight](flight.png)", ""] + md_flight(res["flight"],
                                                                             order, duration)
    atomic_write_text(out / "robustness.md", "\n".join(md) + "\n")
    return sorted(out.iterdir())
