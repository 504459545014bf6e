"""Report of ``nnbc heldout`` (docs/heldout.md): tables, targets, figures, heldout.md.

Outputs (atomic writes, the report last; ``nnbc heldout`` writes them into the temporary
folder of an :class:`nnbc.fileio.OutputTransaction`, which adds ``manifest.json``):
``heldout_runs.csv/.json`` (one record per run), ``heldout_summary.csv`` (mean and std
over seeds per family x zone x noise x compensator), ``flight.csv``, ``paper.csv``,
``targets.json``, ``errors.png``, ``estimates.png``, ``traces.png``,
``identifiability.png`` and ``identifiability_triangle.png`` (not with ``--quick``),
``heldout.md``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nnbc.fileio import atomic_write_text, to_json
from nnbc.report.fmt import NOISE_FLOOR, pm
from nnbc.sim.results import clean_value as _clean
from nnbc.studies.heldout import CONSTANT, FAMILIES, LEAD_INTEGRAL, NEW, NOISES, ZONES, stats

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
         "max_abs_error": "LVDT units", "tv_command": "command units"}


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
                lo = [r["edge_lower_estimate"] for r in cr]
                up = [r["edge_upper_estimate"] for r in cr]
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
                    "edges; axis clipped at +-0.25 around the centre)", fontsize=9)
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


def identifiability_figure(path, family: str = "staircase", seed: int = 0):
    """nn-zone's edge estimates over one staircase per zone condition (noise 0, seed 0)
    against the true edges, with the reference and position: which edge is learned when."""
    import matplotlib.pyplot as plt

    from nnbc.report.plots import REF_STYLE
    from nnbc.studies.heldout import estimate_traces

    tr = estimate_traces(family, seed)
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


def _md_flight(flights, names):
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


def _csv(rows):
    from nnbc.report.tables import table_csv

    return table_csv([{k: _clean(v) for k, v in r.items()} for r in rows])


def write_report(out, data: dict, command: str = "nnbc heldout") -> dict:
    """Write every output of the suite ``data`` (:func:`studies.heldout.run_suite`) into
    ``out``; returns ``{"summary": rows, "targets": checks}``."""
    from nnbc.parallel import run_jobs

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    recs, flights, paper = data["records"], data["flights"], data["paper"]
    names = data["names"]
    rows = summarize(recs)
    checks = targets(rows, flights, paper, names)
    run_jobs([(_errors_figure, (rows, names, out / "errors.png"), {}),
              (_estimates_figure, (recs, names, out / "estimates.png"),
               {}),
              (_traces_figure, (data["traces"], names, out / "traces.png"), {})]
             + ([(identifiability_figure, (out / "identifiability.png",), {}),
                 (identifiability_figure, (out / "identifiability_triangle.png", "triangle"), {})]
                if NEW in names and not data.get("quick") else []))
    atomic_write_text(out / "heldout_runs.csv", _csv(recs))
    atomic_write_text(out / "heldout_runs.json", to_json(
        [{k: _clean(v) for k, v in r.items()} for r in recs], indent=1) + "\n")
    atomic_write_text(out / "heldout_summary.csv", _csv(rows))
    atomic_write_text(out / "flight.csv", _csv(flights))
    atomic_write_text(out / "paper.csv", _csv(paper))
    atomic_write_text(out / "targets.json", to_json(
        [{k: _clean(v) for k, v in c.items()} for c in checks], indent=1) + "\n")
    n_runs = len(recs) + len(flights) + len(paper)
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
    md += [
           f"## Flights ({data.get('flight_duration', 600):g} s, fluid 20 -> 110 degC, "
           "noise 1e-3)", ""] + _md_flight(flights, names)
    md += ["## The paper's experiments (pulse: the tuning set; sine)", ""] + _md_paper(
        paper, names)
    atomic_write_text(out / "heldout.md", "\n".join(md) + "\n")
    return {"summary": rows, "targets": checks}
