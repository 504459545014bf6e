"""Report of ``nnbc heldout`` (docs/heldout.md): tables, targets, figures, heldout.md.

Outputs (atomic writes, the report last; ``nnbc heldout`` writes them into the temporary
folder of an :class:`nnbc.fileio.OutputTransaction`, which adds ``manifest.json``):
``heldout_runs.csv/.json`` (one record per run), ``heldout_summary.csv`` (mean and std
over seeds per family x zone x noise x compensator), ``flight.csv``, ``paper.csv``,
``targets.json``, ``errors.png``, ``estimates.png``, ``traces.png``,
``identifiability.png`` and ``identifiability_triangle.png`` (not with ``--quick``);
issue #22's cases: ``cases_runs.csv/.json``, ``cases_summary.csv``, ``case_checks.csv/.json``
(every compensator against the better of lead-integral and nn-zone per case),
``cases.png``; ``heldout.md``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nnbc.fileio import atomic_write_text, to_json
from nnbc.report.fmt import NOISE_FLOOR, pm
from nnbc.sim.results import clean_value as _clean
from nnbc.studies.heldout import (
    CASE_CONDITIONS,
    CASE_FAMILIES,
    CASE_SEED0,
    CONSTANT,
    FAMILIES,
    HOLD_FAMILIES,
    LEAD_INTEGRAL,
    NEW,
    NOISES,
    NOISY_CONDITIONS,
    NULL_COMP,
    ZONES,
    stats,
)

#: The main metric of each family in the tables.
MAIN = {"staircase": "sse_mean", "multisine": "iae", "triangle": "iae"}
TARGET_ZONES = list(ZONES)


def _f(v, std=None):
    """An error or metric cell (3 significant figures, ``<1e-9`` below the solver's
    rounding, the std only where the seeds differ): :func:`nnbc.report.fmt.pm`."""
    return pm(v, std, sig=3, floor=NOISE_FLOOR)


#: Units of the tables' quantities (docs/model.md: positions and errors in LVDT units,
#: the valve command in command units).
UNITS = {"sse_mean": "LVDT units", "iae": "LVDT units · s", "rms_error": "LVDT units",
         "max_abs_error": "LVDT units", "tv_command": "command units",
         "hold_error": "LVDT units"}


def _target_unit(target: str) -> str:
    """The unit of a target check's measured value and bound (from its wording)."""
    if "% of the true width" in target:
        return "% of the true width"
    if "divergence" in target:
        return "runs"
    if "TV" in target:
        return UNITS["tv_command"]
    if "iae" in target.lower():
        return UNITS["iae"]
    return UNITS["sse_mean"]  # plateau error / pulse sse_mean


def summarize(recs) -> list[dict]:
    """Mean and std over seeds of every metric, per family x zone x noise x compensator."""
    groups: dict = {}
    for r in recs:
        groups.setdefault((r["family"], r["zone"], r["noise"], r["compensator"]), []).append(r)
    rows = []
    for (fam, zone, noise, comp), rs in groups.items():
        ok = [r for r in rs if not r["diverged"]]
        row = {"family": fam, "zone": zone, "noise": noise, "compensator": comp,
               "runs": len(rs), "diverged": len(rs) - len(ok)}
        for m in ("sse_mean", "iae", "tv_command", "max_abs_error", "null_bias_estimate",
                  "edge_lower_estimate", "edge_upper_estimate"):
            row[m], row[m + "_std"] = stats([r[m] for r in ok])
        row["true_a"], row["true_b"] = rs[0].get("true_a"), rs[0].get("true_b")
        for m, truth in (("null_bias_estimate", None), ("edge_lower_estimate", "true_a"),
                         ("edge_upper_estimate", "true_b")):
            errs = []
            for r in ok:
                if r[m] is None or r.get("true_a") is None:
                    continue
                w = r["true_b"] - r["true_a"]
                tv = 0.5 * (r["true_a"] + r["true_b"]) if truth is None else r[truth]
                errs.append(abs(r[m] - tv) / w)
            row[m.replace("_estimate", "_err_max")] = max(errs) if errs else None
        rows.append(row)
    return rows


def _row(rows, fam, zone, noise, comp):
    return next((r for r in rows if r["family"] == fam and r["zone"] == zone
                 and r["noise"] == noise and r["compensator"] == comp), None)


def targets(rows, flights, paper, names) -> list[dict]:
    """The held-out targets for ``nn-zone``: one record per check, with the measured values
    and ``ok`` (None where a needed compensator was not run)."""
    out = []
    if NEW not in names:
        return out

    def add(target, where, value, bound, ok):
        out.append({"target": target, "where": where, "value": value, "bound": bound,
                    "ok": ok})

    for zone in TARGET_ZONES:
        r = _row(rows, "staircase", zone, "noise0", NEW)
        li = _row(rows, "staircase", zone, "noise0", LEAD_INTEGRAL)
        cb = _row(rows, "staircase", zone, "noise0", CONSTANT)
        if r and li and cb and None not in (r["sse_mean"], li["sse_mean"], cb["sse_mean"]):
            bound = min(li["sse_mean"], cb["sse_mean"] / 8)
            add("staircase plateau error <= lead-integral and <= constant-bias / 8", zone,
                r["sse_mean"], bound, r["sse_mean"] <= bound)
    for zone in TARGET_ZONES:
        r = _row(rows, "triangle", zone, "noise0", NEW)
        li = _row(rows, "triangle", zone, "noise0", LEAD_INTEGRAL)
        if r and li:
            add("triangle IAE <= lead-integral", zone, r["iae"], li["iae"],
                r["iae"] <= li["iae"])
    for zone in TARGET_ZONES:
        r = _row(rows, "staircase", zone, "noise0", NEW)
        if r and r["null_bias_err_max"] is not None:
            # in % of the true width, as the zone-estimates table
            add("null-bias estimate error [% of the true width] <= 10 (worst seed)", zone,
                100 * r["null_bias_err_max"], 10.0, r["null_bias_err_max"] <= 0.10)
            e = max(r["edge_lower_err_max"], r["edge_upper_err_max"])
            add("each edge estimate error [% of the true width] <= 15 (worst seed)", zone,
                100 * e, 15.0, e <= 0.15)
    for fam in FAMILIES:
        for zone in TARGET_ZONES:
            r = _row(rows, fam, zone, "noise1e-3", NEW)
            cb = _row(rows, fam, zone, "noise1e-3", CONSTANT)
            if r and cb:
                add("noise 1e-3: command TV <= 3x constant-bias", f"{fam}, {zone}",
                    r["tv_command"], 3 * cb["tv_command"],
                    r["tv_command"] <= 3 * cb["tv_command"])
    n_div = sum(r["diverged"] for r in rows if r["compensator"] == NEW)
    fl = [f for f in flights if f["compensator"] == NEW]
    add("no divergence (suite runs + flights)", "all", n_div + sum(f["diverged"] for f in fl),
        0, n_div + sum(f["diverged"] for f in fl) == 0)
    # the paper experiments against today's best NN variant (lowest pulse sse)
    from nnbc.compensators import COMPENSATORS
    from nnbc.compensators.nn import NNPaper

    nn_names = [n for n in names if issubclass(COMPENSATORS[n], NNPaper)]
    for fam, m in (("paper-pulse", "sse_mean"), ("paper-pulse", "iae"), ("paper-sine", "iae")):
        def mean_of(comp, fam=fam, m=m):
            v = [p[m] for p in paper if p["family"] == fam and p["compensator"] == comp
                 and not p["diverged"] and p[m] is not None]
            return float(np.mean(v)) if v else None

        best = [(mean_of(n), n) for n in nn_names if mean_of(n) is not None]
        mine = mean_of(NEW)
        if best and mine is not None:
            bv, bn = min(best)
            add(f"paper {fam[6:]} {m} (mean over conditions and seeds) <= best of today's NN "
                f"variants ({bn})", fam, mine, bv, mine <= bv)
    return out


# ------------------------------------------------------------ issue #22's cases
#: Issue #22's targets against the better of lead-integral and nn-zone per case: the
#: main error (hold error or RMS) <= ERR_RATIO x it + ERR_ABS, IAE <= IAE_RATIO x it,
#: command TV <= TV_RATIO (TV_RATIO_NOISY with noise) x lead-integral's, no fault.
ERR_RATIO, ERR_ABS, IAE_RATIO, TV_RATIO, TV_RATIO_NOISY = 1.2, 2e-5, 1.1, 2.0, 1.2
#: Issue #22's honest estimates: every edge flagged identified within EDGE_TOL_PCT % of the
#: true width (at the run's end), the null bias (both flagged) within NULL_BIAS_TOL_PCT %.
EDGE_TOL_PCT, NULL_BIAS_TOL_PCT = 15.0, 10.0
#: The references of the targets.
REFERENCE_COMPS = (LEAD_INTEGRAL, NEW)


def case_main(family: str) -> str:
    """The main error of a case family: the hold error for steps and ramps, the RMS
    error for the sines."""
    return "hold_error" if family in HOLD_FAMILIES else "rms_error"


def case_summary(cases) -> list[dict]:
    """Mean and std over seeds per family x condition x compensator (faulted runs out of
    the means, counted in ``faults``)."""
    groups: dict = {}
    for r in cases:
        groups.setdefault((r["family"], r["condition"], r["compensator"]), []).append(r)
    rows = []
    for (fam, cond, comp), rs in groups.items():
        ok = [r for r in rs if not r["fault"]]
        row = {"family": fam, "condition": cond, "compensator": comp, "runs": len(rs),
               "faults": len(rs) - len(ok), "noisy": cond in NOISY_CONDITIONS}
        for m in ("hold_error", "rms_error", "iae", "tv_command"):
            row[m], row[m + "_std"] = stats([r[m] for r in ok])
        row.update(_estimate_errors(ok))
        rows.append(row)
    return rows


def _estimate_errors(runs) -> dict:
    """Issue #22's honest estimates over ``runs``: how many edges were flagged identified
    (of ``2 len(runs)``), the largest error of a flagged edge in % of the true width at
    the run's end, and of the null bias (both edges flagged) against the true centre;
    None where nothing was flagged or the compensator has no flags."""
    n_id, e_edge, e_nb = 0, [], []
    for r in runs:
        ta, tb = r.get("true_a_end"), r.get("true_b_end")
        if ta is None or tb is None:
            continue
        w = tb - ta
        flags = (r.get("edge_lower_identified"), r.get("edge_upper_identified"))
        for flag, est, true in zip(flags, (r.get("edge_lower_estimate"),
                                           r.get("edge_upper_estimate")), (ta, tb),
                                   strict=True):
            if flag and est is not None:
                n_id += 1
                e_edge.append(100.0 * abs(est - true) / w)
        nb = r.get("null_bias_estimate")
        if all(flags) and nb is not None:
            e_nb.append(100.0 * abs(nb - 0.5 * (ta + tb)) / w)
    return {"edges_identified": n_id, "edge_err_max_pct": max(e_edge) if e_edge else None,
            "null_bias_err_max_pct": max(e_nb) if e_nb else None}


def _crow(rows, fam, cond, comp):
    return next((r for r in rows if r["family"] == fam and r["condition"] == cond
                 and r["compensator"] == comp), None)


def case_checks(crows, names) -> list[dict]:
    """Every compensator but the two references against the better of lead-integral and
    nn-zone on each case (seed means): one record per compensator x case with the
    measured values, the bounds and ``*_ok`` (None where a reference is missing)."""
    out = []
    if not all(c in names for c in REFERENCE_COMPS):
        return out
    for fam in CASE_FAMILIES:
        main = case_main(fam)
        for cond in CASE_CONDITIONS:
            li = _crow(crows, fam, cond, LEAD_INTEGRAL)
            zn = _crow(crows, fam, cond, NEW)
            if li is None or zn is None:
                continue
            refs = [r for r in (li, zn) if r["faults"] == 0]

            def best(m, refs=refs):
                v = [r[m] for r in refs if r[m] is not None]
                return min(v) if v else None

            b_main, b_iae = best(main), best("iae")
            tv_ratio = TV_RATIO_NOISY if cond in NOISY_CONDITIONS else TV_RATIO
            tv_bound = None if li["tv_command"] is None or li["faults"] else \
                tv_ratio * li["tv_command"]
            for c in names:
                if c in REFERENCE_COMPS:
                    continue
                r = _crow(crows, fam, cond, c)
                if r is None:
                    continue
                rec = {"compensator": c, "family": fam, "condition": cond, "metric": main,
                       "error": r[main], "error_best": b_main,
                       "error_bound": None if b_main is None else ERR_RATIO * b_main + ERR_ABS,
                       "iae": r["iae"], "iae_best": b_iae,
                       "iae_bound": None if b_iae is None else IAE_RATIO * b_iae,
                       "tv_command": r["tv_command"], "tv_lead_integral": li["tv_command"],
                       "tv_bound": tv_bound, "faults": r["faults"]}
                for k in ("error", "iae", "tv"):
                    v = rec["tv_command" if k == "tv" else k]
                    bound = rec[f"{k}_bound"]
                    rec[f"{k}_ok"] = None if bound is None or v is None else v <= bound
                rec["fault_ok"] = r["faults"] == 0
                # an estimate flagged identified must be right (none flagged: nothing
                # claimed, nothing wrong)
                rec["edges_identified"] = r.get("edges_identified", 0)
                rec["edge_err_max_pct"] = r.get("edge_err_max_pct")
                rec["null_bias_err_max_pct"] = r.get("null_bias_err_max_pct")
                rec["estimates_ok"] = (
                    (rec["edge_err_max_pct"] is None or rec["edge_err_max_pct"] <= EDGE_TOL_PCT)
                    and (rec["null_bias_err_max_pct"] is None
                         or rec["null_bias_err_max_pct"] <= NULL_BIAS_TOL_PCT))
                rec["ok"] = (None if None in (rec["error_ok"], rec["iae_ok"], rec["tv_ok"])
                             else all((rec["error_ok"], rec["iae_ok"], rec["tv_ok"],
                                       rec["fault_ok"], rec["estimates_ok"])))
                out.append(rec)
    return out


def _yes(ok) -> str:
    return "-" if ok is None else ("yes" if ok else "NO")


def _md_case_counts(checks, names):
    out = ["| compensator | cases | error met | IAE met | TV met | no fault | estimates right "
           "| all met |",
           "|---|---|---|---|---|---|---|---|"]
    for c in names:
        cs = [k for k in checks if k["compensator"] == c]
        if not cs:
            continue
        cells = [sum(bool(k[f]) for k in cs) for f in ("error_ok", "iae_ok", "tv_ok",
                                                     "fault_ok", "estimates_ok", "ok")]
        mark = f"**{c}**" if c == NULL_COMP else c
        out.append(f"| {mark} | {len(cs)} | " + " | ".join(str(v) for v in cells) + " |")
    return out + [""]


def _md_case_detail(checks, comp):
    out = ["| family | condition | error [LVDT units] | better of the two [LVDT units] | "
           "error met | IAE [LVDT units · s] | better IAE [LVDT units · s] | IAE met | "
           "TV [command units] | TV bound [command units] | TV met | faults | "
           "edges flagged identified | worst flagged edge [% of width] | "
           "worst null bias [% of width] |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for k in checks:
        if k["compensator"] != comp:
            continue
        out.append(f"| {k['family']} | {k['condition']} | {_f(k['error'])} | "
                   f"{_f(k['error_best'])} | {_yes(k['error_ok'])} | {_f(k['iae'])} | "
                   f"{_f(k['iae_best'])} | {_yes(k['iae_ok'])} | {_f(k['tv_command'])} | "
                   f"{_f(k['tv_bound'])} | {_yes(k['tv_ok'])} | {k['faults']} | "
                   f"{k['edges_identified']} | {_f(k['edge_err_max_pct'])} | "
                   f"{_f(k['null_bias_err_max_pct'])} |")
    return out + [""]


def _md_case_family(crows, names, fam, metric):
    conds = list(CASE_CONDITIONS)
    unit = UNITS[metric]
    out = [f"**{fam}: {metric} [{unit}]** (mean ± std over seeds; `(n fault)` faulted "
           "runs, left out of the mean)", "",
           "| compensator | " + " | ".join(f"{c} [{unit}]" for c in conds) + " |",
           "|---|" + "---|" * len(conds)]
    for c in names:
        cells = []
        for cond in conds:
            r = _crow(crows, fam, cond, c)
            cells.append("-" if r is None else _f(r[metric], r[metric + "_std"])
                         + (f" ({r['faults']} fault)" if r["faults"] else ""))
        mark = f"**{c}**" if c in (NULL_COMP, *REFERENCE_COMPS) else c
        out.append(f"| {mark} | " + " | ".join(cells) + " |")
    return out + [""]


def _cases_figure(crows, names, path):
    """Per case family: each compensator's main error (hold error or RMS) per condition,
    mean over seeds with +-1 std, log axis; the references and nn-null drawn larger."""
    import matplotlib.pyplot as plt

    from nnbc.report.plots import color_of

    fams = list(CASE_FAMILIES)
    conds = list(CASE_CONDITIONS)
    fig, ax = plt.subplots(len(fams), 1, figsize=(13, 3.4 * len(fams)), squeeze=False,
                           layout="constrained")
    x = np.arange(len(conds))
    step = 0.8 / max(1, len(names))
    big = (NULL_COMP, *REFERENCE_COMPS)
    for a, fam in zip(ax[:, 0], fams, strict=True):
        m = case_main(fam)
        for k, comp in enumerate(names):
            got = [_crow(crows, fam, c, comp) or {} for c in conds]
            y = np.array([np.nan if g.get(m) is None else g[m] for g in got])
            sd = np.array([np.nan if g.get(m + "_std") is None else g[m + "_std"]
                           for g in got])
            lo = np.where(np.isfinite(sd), np.minimum(sd, 0.9 * y), 0.0)
            a.errorbar(x - 0.4 + (k + 0.5) * step, y, yerr=[lo, np.nan_to_num(sd)], fmt="o",
                       ms=6 if comp in big else 3.5, color=color_of(comp, names),
                       elinewidth=0.8, capsize=1.5, label=comp,
                       mec="k" if comp in big else "none")
        a.set_yscale("log")
        a.set_xticks(x)
        a.set_xticklabels(conds, fontsize=8)
        a.set_title(fam, fontsize=9)
        a.set_ylabel(("hold error" if m == "hold_error" else "RMS error")
                     + " [LVDT units]", fontsize=8)
        a.grid(True, axis="y", alpha=0.3)
    h, lab = ax[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncols=min(6, len(lab)), fontsize=8)
    fig.suptitle("Issue #22 cases: main error per condition, mean over seeds, +-1 std; "
                 "lower is better")
    _save(fig, path)


# ------------------------------------------------------------------------- figures
def _save(fig, path):
    """Write ``fig`` (a pyplot figure) atomically and close it, also on an interrupt."""
    import matplotlib.pyplot as plt

    from nnbc.report.plots import savefig

    try:
        savefig(fig, path)
    finally:
        plt.close(fig)


#: Units of the suite's main metrics (the y axes of errors.png).
MAIN_UNITS = {"sse_mean": "plateau error [LVDT units]", "iae": "IAE [LVDT units · s]"}


def _errors_figure(rows, names, path):
    """Per family and noise: each compensator's mean over seeds (a dot) with +-1 std
    (whiskers) per zone condition, on a log axis (dots, not bars: a bar's height on a
    log axis depends on where the axis starts); nn-zone drawn larger; the legend below
    the panels."""
    import matplotlib.pyplot as plt

    from nnbc.report.plots import color_of

    fams = list(FAMILIES)
    fig, ax = plt.subplots(2, len(fams), figsize=(5 * len(fams), 8.0), squeeze=False,
                           layout="constrained")
    zones = list(ZONES)
    x = np.arange(len(zones))
    step = 0.8 / max(1, len(names))
    for j, fam in enumerate(fams):
        for i, noise in enumerate(NOISES):
            a = ax[i, j]
            for k, comp in enumerate(names):
                got = [_row(rows, fam, z, noise, comp) or {} for z in zones]
                y = np.array([np.nan if g.get(MAIN[fam]) is None else g[MAIN[fam]]
                              for g in got])
                sd = np.array([np.nan if g.get(MAIN[fam] + "_std") is None
                               else g[MAIN[fam] + "_std"] for g in got])
                lo = np.where(np.isfinite(sd), np.minimum(sd, 0.9 * y), 0.0)  # log axis
                a.errorbar(x - 0.4 + (k + 0.5) * step, y, yerr=[lo, np.nan_to_num(sd)],
                           fmt="o", ms=6 if comp == NEW else 3.5, color=color_of(comp),
                           elinewidth=0.8, capsize=1.5, label=comp,
                           mec="k" if comp == NEW else "none")
            a.set_yscale("log")
            a.set_xticks(x)
            a.set_xticklabels(zones, fontsize=8)
            a.set_title(f"{fam}, {noise}", fontsize=9)
            a.set_ylabel(MAIN_UNITS.get(MAIN[fam], MAIN[fam]), fontsize=8)
            a.grid(True, axis="y", alpha=0.3)
    h, lab = ax[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncols=min(6, len(lab)), fontsize=8)
    fig.suptitle("Held-out suite: mean over seeds, +-1 std (staircase: plateau error; "
                 "others: IAE); lower is better")
    _save(fig, path)


def _estimates_figure(recs, names, path):
    """The learned inverse against the true one: estimated edges and centre vs the true
    ones after each 40 s staircase, every seed, with the error in % of the true width."""
    import matplotlib.pyplot as plt

    from nnbc.report.plots import color_of

    comps = [c for c in names if any(r["compensator"] == c and
                                     r["edge_upper_estimate"] is not None for r in recs)]
    zones = list(ZONES)
    a0 = min(r["true_a"] for r in recs)
    b0 = max(r["true_b"] for r in recs)
    fig, ax = plt.subplots(2, len(NOISES), figsize=(12, 8), squeeze=False)
    for j, noise in enumerate(NOISES):
        a, ae = ax[0, j], ax[1, j]
        for zi, z in enumerate(zones):
            rs = [r for r in recs if r["family"] == "staircase" and r["zone"] == z
                  and r["noise"] == noise]
            if not rs:
                continue
            ta, tb = rs[0]["true_a"], rs[0]["true_b"]
            # the true inverse's compensation: a for r < 0, b for r > 0
            a.plot([zi - 0.45, zi + 0.45], [ta, ta], "k-", lw=2)
            a.plot([zi - 0.45, zi + 0.45], [tb, tb], "k-", lw=2)
            for k, c in enumerate(comps):
                cr = [r for r in rs if r["compensator"] == c and not r["diverged"]]
                off = zi - 0.35 + 0.7 * (k + 0.5) / max(1, len(comps))
                # an edge not identified has no estimate to draw (None)
                lo = [r["edge_lower_estimate"] for r in cr
                      if r["edge_lower_estimate"] is not None]
                up = [r["edge_upper_estimate"] for r in cr
                      if r["edge_upper_estimate"] is not None]
                col = color_of(c, names)
                a.plot([off] * len(lo), lo, "v", color=col, ms=4,
                       label=c if zi == 0 else None)
                a.plot([off] * len(up), up, "^", color=col, ms=4)
                w = tb - ta
                ae.plot([off] * len(lo), [100 * (v - ta) / w for v in lo], "v", color=col,
                        ms=4, label=c if zi == 0 else None)
                ae.plot([off] * len(up), [100 * (v - tb) / w for v in up], "^", color=col,
                        ms=4)
        for aa in (a, ae):
            aa.set_xticks(np.arange(len(zones)))
            aa.set_xticklabels(zones, fontsize=8)
            aa.grid(True, alpha=0.3)
        ae.axhspan(-15, 15, color="0.9", zorder=0)
        dur = max((r.get("duration") or 0.0 for r in recs if r["family"] == "staircase"),
                  default=0.0)
        a.set_title(f"edge estimates after a {dur:g} s staircase, {noise}\n(black: true "
                    "edges; edges not identified not drawn; axis clipped at +-0.25 around "
                    "the centre)", fontsize=9)
        a.set_ylim(0.5 * (a0 + b0) - 0.25, 0.5 * (a0 + b0) + 0.25)
        ae.set_title("estimate error [% of the true width] (grey: +-15 %; clipped at "
                     "+-120 %)", fontsize=9)
        ae.set_ylim(-120, 120)
        a.set_ylabel("edge estimate [command units]\n(v: lower edge, ^: upper edge)")
        ae.set_ylabel("estimate error [% of the true width]")
    if ax[0, 0].get_legend_handles_labels()[0]:  # none without an estimating compensator
        ax[0, 0].legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def _traces_figure(traces, names, path):
    import matplotlib.pyplot as plt

    from nnbc.report.plots import color_of

    show = [c for c in (CONSTANT, LEAD_INTEGRAL, "nn-tracking", "adaptive-inverse", NEW)
            if c in names]
    panels = [("staircase", "shift+0.08"), ("staircase", "width1.5"),
              ("triangle", "shift-0.08"), ("multisine", "width0.6")]
    fig, ax = plt.subplots(len(panels), 1, figsize=(11, 2.8 * len(panels)), squeeze=False)
    for a, (fam, zone) in zip(ax[:, 0], panels, strict=True):
        for c in show:
            tr = traces.get((fam, zone, "noise0", c))
            if tr is None:
                continue
            t, ref, y, _ = tr
            a.plot(t, ref - y, color=color_of(c, names), lw=0.7, label=c)
        a.set_title(f"{fam}, {zone}, noise 0, seed 0: error", fontsize=9)
        a.set_ylim(-0.05, 0.05)
        a.grid(True, alpha=0.3)
    ax[0, 0].legend(fontsize=7, ncol=len(show))
    ax[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    _save(fig, path)


def identifiability_figure(tr, path, family: str = "staircase", seed: int = 0):
    """nn-zone's edge estimates ``tr`` (:func:`nnbc.studies.heldout.estimate_traces` of
    ``family`` and ``seed``) over one run per zone condition against the true edges, with
    the reference and position: which edge is learned when."""
    import matplotlib.pyplot as plt

    from nnbc.report.plots import REF_STYLE

    fig, ax = plt.subplots(len(tr), 2, figsize=(12, 2.4 * len(tr)), squeeze=False,
                           gridspec_kw={"width_ratios": [3, 2]})
    for i, (zone, (tk, ah, bh, ta, tb, tl, ref, y)) in enumerate(tr.items()):
        a = ax[i, 0]
        a.plot(tk, ah, "b-", lw=1, label="a_hat")
        a.plot(tk, bh, "r-", lw=1, label="b_hat")
        a.axhline(ta, color="b", ls="--", lw=0.8, label="true a")
        a.axhline(tb, color="r", ls="--", lw=0.8, label="true b")
        w = tb - ta
        for v in (ta, tb):
            a.axhspan(v - 0.15 * w, v + 0.15 * w, color="0.9", zorder=0)
        a.set_title(f"{zone}: edge estimates (grey: +-15 % of the true width)", fontsize=9)
        a.grid(True, alpha=0.3)
        b = ax[i, 1]
        b.plot(tl, ref, lw=0.8, **REF_STYLE)
        b.plot(tl, y, "g-", lw=0.8)
        b.set_title(f"{zone}: reference (dashed) and position", fontsize=9)
        b.grid(True, alpha=0.3)
    ax[0, 0].legend(fontsize=7, ncol=4)
    ax[-1, 0].set_xlabel("time [s]")
    ax[-1, 1].set_xlabel("time [s]")
    fig.suptitle(f"nn-zone on the held-out {family} (reference seed 1000 + {seed}, "
                 "noise 0): which edge is learned when")
    fig.tight_layout()
    _save(fig, path)


# ------------------------------------------------------------------------- markdown
def _md_family(rows, names, fam, noise, metric):
    zones = list(ZONES)
    unit = UNITS[metric]
    out = [f"**{fam}, {noise}: {metric} [{unit}]** (mean ± std over seeds, no ± part where "
           "every seed gave the same value; `(n div)` diverged runs)",
           "", "| compensator | " + " | ".join(f"{z} [{unit}]" for z in zones) + " |",
           "|---|" + "---|" * len(zones)]
    for c in names:
        cells = []
        for z in zones:
            r = _row(rows, fam, z, noise, c)
            cells.append("-" if r is None else _f(r[metric], r[metric + "_std"])
                         + (f" ({r['diverged']} div)" if r["diverged"] else ""))
        mark = f"**{c}**" if c == NEW else c
        out.append(f"| {mark} | " + " | ".join(cells) + " |")
    return out + [""]


def _md_estimates(rows, names):
    out = ["| compensator | noise | " + " | ".join(f"{z} [% of the true width]" for z in ZONES)
           + " |", "|---|---|" + "---|" * len(ZONES)]
    for c in names:
        for noise in NOISES:
            cells = []
            any_ = False
            for z in ZONES:
                r = _row(rows, "staircase", z, noise, c)
                if r is None or r["null_bias_err_max"] is None:
                    cells.append("-")
                    continue
                any_ = True
                lo, up = r["edge_lower_err_max"], r["edge_upper_err_max"]
                cells.append(" / ".join(_f(None if e is None else 100 * e)
                                        for e in (r["null_bias_err_max"], lo, up)))
            if any_:
                out.append(f"| {c} | {noise} | " + " | ".join(cells) + " |")
    return out + [""]


def _md_flight(flights, names, family: str = "flight"):
    flights = [f for f in flights if f.get("family", "flight") == family]
    out = ["| compensator | seeds | diverged | IAE [LVDT units · s] | RMS error [LVDT units] "
           "| max abs error [LVDT units] | TV command [command units] |",
           "|---|---|---|---|---|---|---|"]
    for c in names:
        rs = [f for f in flights if f["compensator"] == c]
        if not rs:
            continue
        ok = [f for f in rs if not f["diverged"]]
        cells = [_f(*stats([f[m] for f in ok])) for m in
                 ("iae", "rms_error", "max_abs_error", "tv_command")]
        out.append(f"| {c} | {len(rs)} | {len(rs) - len(ok)} | " + " | ".join(cells) + " |")
    return out + [""]


def _paper_conditions(paper) -> list[str]:
    """The paper experiments' conditions in the scenario's order (nominal first), any
    other condition after them in order of appearance."""
    from nnbc.scenario.spec import default

    seen = list(dict.fromkeys(p["zone"] for p in paper))
    order = [c for c in default().conditions if c in seen]
    return order + [c for c in seen if c not in order]


def _md_paper(paper, names):
    conds = _paper_conditions(paper)
    out = ["| compensator | " + " | ".join(f"pulse sse, {c} [LVDT units]" for c in conds)
           + " | pulse IAE (mean) [LVDT units · s] | sine IAE (mean) [LVDT units · s] "
           "| diverged |",
           "|---|" + "---|" * (len(conds) + 3)]
    for c in names:
        def m(fam, key, cond=None, c=c):
            v = [p[key] for p in paper if p["family"] == fam and p["compensator"] == c
                 and (cond is None or p["zone"] == cond) and not p["diverged"]
                 and p[key] is not None]
            return float(np.mean(v)) if v else None
        cells = [_f(m("paper-pulse", "sse_mean", k)) for k in conds]
        div = sum(p["diverged"] for p in paper if p["compensator"] == c)
        out.append(f"| {c} | " + " | ".join(cells) + f" | {_f(m('paper-pulse', 'iae'))} | "
                   f"{_f(m('paper-sine', 'iae'))} | {div} |")
    return out + [""]


def _md_cases(crows, cchecks, names, data) -> list[str]:
    """The section of issue #22's cases."""
    if not crows:
        return []
    def keys(vals):
        return ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                         for k, v in vals.items()) or "the identified zone"

    conds = ", ".join(f"`{c}` ({keys(vals)})" for c, vals in CASE_CONDITIONS.items())
    md = ["## Issue #22 cases: against the better of lead-integral and nn-zone", "",
          "Held out: nothing was tuned on these families, conditions or seeds (case seed "
          f"i = {CASE_SEED0} + i draws the NN weights, the noise and the reference's "
          "levels or phase). Families: " + ", ".join(
              f"`{f}` ({CASE_FAMILIES[f][0]}, {CASE_FAMILIES[f][1]:g} s)" for f in CASE_FAMILIES)
          + (" (shortened with --quick)" if data.get("quick") else "") + ". Conditions: "
          + conds + ".", "",
          f"Targets (issue #22), on seed means: main error (hold error = mean |e| over the "
          f"last 20 % of each hold, for steps and ramps; RMS error for the sines) <= "
          f"{ERR_RATIO:g}x the better of lead-integral and nn-zone + {ERR_ABS:g}; IAE <= "
          f"{IAE_RATIO:g}x the better; command TV <= {TV_RATIO:g}x lead-integral's "
          f"({TV_RATIO_NOISY:g}x with noise); no fault; every edge flagged identified "
          f"within {EDGE_TOL_PCT:g} % of the true width at the run's end, the null bias "
          f"(both flagged) within {NULL_BIAS_TOL_PCT:g} %.", "",
          "![cases](cases.png)", ""]
    if cchecks:
        md += ["Checks met per compensator (of its cases):", ""]
        md += _md_case_counts(cchecks, names)
    if NULL_COMP in names:
        md += [f"### {NULL_COMP} against the better of lead-integral and nn-zone", ""]
        md += _md_case_detail(cchecks, NULL_COMP)
    else:
        md += [f"`{NULL_COMP}` is not registered in this build: its comparison is skipped "
               "(the tables below show every registered compensator).", ""]
    for fam in CASE_FAMILIES:
        md += _md_case_family(crows, names, fam, case_main(fam))
    md += ["**Command total variation**", ""]
    for fam in CASE_FAMILIES:
        md += _md_case_family(crows, names, fam, "tv_command")
    return md


def _csv(rows):
    from nnbc.report.tables import table_csv

    return table_csv([{k: _clean(v) for k, v in r.items()} for r in rows])


def write_report(out, data: dict, command: str = "nnbc heldout") -> dict:
    """Write every output of the suite ``data`` (:func:`studies.heldout.run_suite`) into
    ``out``; returns ``{"summary": rows, "targets": checks, "case_checks": ...}``."""
    from nnbc.parallel import run_jobs

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    recs, flights, paper = data["records"], data["flights"], data["paper"]
    names = data["names"]
    rows = summarize(recs)
    checks = targets(rows, flights, paper, names)
    cases = data.get("cases", [])
    crows = case_summary(cases)
    cchecks = case_checks(crows, names)
    est = data.get("estimate_traces") or {}
    run_jobs([(_errors_figure, (rows, names, out / "errors.png"), {}),
              (_estimates_figure, (recs, names, out / "estimates.png"), {}),
              (_traces_figure, (data["traces"], names, out / "traces.png"), {})]
             + ([(_cases_figure, (crows, names, out / "cases.png"), {})] if crows else [])
             + [(identifiability_figure,
                 (est[fam], out / ("identifiability.png" if fam == "staircase"
                                   else f"identifiability_{fam}.png"), fam), {})
                for fam in est])
    atomic_write_text(out / "heldout_runs.csv", _csv(recs))
    atomic_write_text(out / "heldout_runs.json", to_json(
        [{k: _clean(v) for k, v in r.items()} for r in recs], indent=1) + "\n")
    atomic_write_text(out / "heldout_summary.csv", _csv(rows))
    atomic_write_text(out / "flight.csv", _csv(flights))
    atomic_write_text(out / "paper.csv", _csv(paper))
    atomic_write_text(out / "cases_runs.csv", _csv(cases))
    atomic_write_text(out / "cases_runs.json", to_json(
        [{k: _clean(v) for k, v in r.items()} for r in cases], indent=1) + "\n")
    atomic_write_text(out / "cases_summary.csv", _csv(crows))
    atomic_write_text(out / "case_checks.csv", _csv(cchecks))
    atomic_write_text(out / "case_checks.json", to_json(
        [{k: _clean(v) for k, v in c.items()} for c in cchecks], indent=1) + "\n")
    atomic_write_text(out / "targets.json", to_json(
        [{k: _clean(v) for k, v in c.items()} for c in checks], indent=1) + "\n")
    n_runs = len(recs) + len(flights) + len(paper) + len(cases)
    md = ["# nnbc held-out evaluation", "",
          f"Command: `{command}`; {n_runs} runs in {data['elapsed']:.1f} s"
          + (" (quick: shortened references, not the suite of docs/heldout.md)"
             if data.get("quick") else "") + f"; {data['seeds']} seeds per case.", "",
          "Split (docs/heldout.md): compensator settings were chosen on the paper's pulse "
          "experiment only; every family below is held out and reported, never tuned on. "
          f"Seed i draws the NN weights, the noise and the reference realisation "
          f"{1000}+i (staircase levels and holds, multisine phases).", "",
          "## Targets for nn-zone", "",
          "| target | where | measured | bound | unit | met |", "|---|---|---|---|---|---|"]
    md += [f"| {c['target']} | {c['where']} | {_f(c['value'])} | {_f(c['bound'])} | "
           f"{_target_unit(c['target'])} | {'yes' if c['ok'] else 'NO'} |" for c in checks]
    met = sum(bool(c["ok"]) for c in checks)
    md += ["", f"{met} of {len(checks)} checks met.", "",
           "## Errors", "", "![errors](errors.png)", ""]
    for fam in FAMILIES:
        for noise in NOISES:
            md += _md_family(rows, names, fam, noise, MAIN[fam])
    md += ["## Command total variation", ""]
    for fam in FAMILIES:
        md += _md_family(rows, names, fam, "noise1e-3", "tv_command")
    md += ["## Zone estimates after the staircase", "",
           "Worst seed: |null-bias estimate - true centre| / true width, |lower edge "
           "estimate - a| / width, |upper - b| / width, in % of the true width (targets "
           "10 / 15 / 15). "
           "lead-integral's null-bias estimate is bias + integral; the NN variants' edges "
           "are NN2 evaluated at a normalised first input of -1 / +1 with de/dt = 0.", "",
           "![estimates](estimates.png)", ""] + _md_estimates(rows, names)
    md += ["## Error traces (seed 0)", "", "![traces](traces.png)", ""]
    if NEW in names and not data.get("quick"):
        md += ["## nn-zone: which edge is learned when", "",
               "![identifiability](identifiability.png)", "",
               "![identifiability, triangle](identifiability_triangle.png)", ""]
    md += _md_cases(crows, cchecks, names, data)
    md += [
           f"## Flights ({data.get('flight_duration', 600):g} s, fluid 20 -> 110 degC, "
           "noise 1e-3)", ""] + _md_flight(flights, names)
    if any(f.get("family") == "flight-real" for f in flights):
        md += [f"## Flights with a real valve ({data.get('flight_duration', 600):g} s, fluid "
               "20 -> 110 degC, LVDT noise 3e-3 with 16-bit quantisation, smooth null "
               f"region; profile seed {CASE_SEED0})", ""] + _md_flight(flights, names,
                                                                     "flight-real")
    md += ["## The paper's experiments (pulse: the tuning set; sine)", ""] + _md_paper(
        paper, names)
    atomic_write_text(out / "heldout.md", "\n".join(md) + "\n")
    return {"summary": rows, "targets": checks, "case_checks": cchecks}
