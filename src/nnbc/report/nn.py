"""NN-specific parts of the report (rendering only; the runs are
:mod:`nnbc.studies.divergence`'s): the paper's Fig. 5 / Fig. 6 comparisons, the learned
compensation against the true modified inverse, the targets table, the sign diagnosis of
law (15) and the 60 s repeated-pulse divergence check.

:func:`nn_sections` returns the markdown of the comparison and appends its figures to a
job list (drawn by the caller's pool); :func:`diagnosis_section` and
:func:`long_summary` render the two studies' results.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nnbc.compensators.base import Context
from nnbc.compensators.nn import NNPaper
from nnbc.kernels.codes import Kind
from nnbc.report import plots
from nnbc.report.fmt import err, num
from nnbc.studies.divergence import BEST, PAPER


def best_nn(results, scn) -> str:
    """The variant of the paper's NN (eqs. 9-16: ``NNPaper`` and its corrections) with the
    lowest pulse steady-state error, mean over conditions and seeds (the figures and the
    targets table show it; ``BEST`` if none ran).  ``nn-zone`` is another network, not a
    variant of the paper's: it is shown beside it."""
    scores = {}
    for name, comp in scn.compensators.items():
        if not isinstance(comp, NNPaper):
            continue
        vals = [_mean(results, c, "pulse", name, "sse_mean")[0] for c in scn.conditions]
        if vals and all(v is not None for v in vals):
            scores[name] = float(np.mean(vals))
    return min(scores, key=scores.get) if scores else BEST


BASE = "constant-bias"
ORACLE = "oracle-inverse"


def _pick(results, cond, ref, comp, seed=0):
    for r in results:
        m = r.meta
        if (m["condition"] == cond and m["reference"] == ref and m["compensator"] == comp
                and m["seed"] == seed):
            return r
    return None


def _mean(results, cond, ref, comp, key):
    vals = [r.metrics.get(key) for r in results
            if r.meta["condition"] == cond and r.meta["reference"] == ref
            and r.meta["compensator"] == comp and not r.diverged]
    vals = [v for v in vals if v is not None]
    return (float(np.mean(vals)), len(vals)) if vals else (None, 0)


def paper_figures(results, scn, out: Path, jobs: list) -> list[str]:
    """Fig. 5 (pulse) and Fig. 6 (sine): constant bias vs the NN compensators (the
    drawing is appended to ``jobs``, see :func:`parallel.run_jobs`)."""
    md = ["## Paper Fig. 5 / Fig. 6: constant bias vs NN bias compensator", "",
          "Reference and positions, error, EHSV command and compensation u - r (for the NN "
          "variants c + w_NN, c = 0.6946 the kept constant bias); representative seed 0.", ""]
    # the paper's comparison, its best corrected variant, and the zone-learning network
    order = list(dict.fromkeys([BASE, PAPER, best_nn(results, scn)]
                               + [n for n in scn.compensators
                                  if scn.compensators[n].kind == Kind.ZONE]))
    for ename, fig in (("pulse", "fig5"), ("sine", "fig6")):
        if ename not in scn.experiments:
            continue
        for cname in scn.conditions:
            reps = [r for r in (_pick(results, cname, ename, c) for c in order) if r]
            if len(reps) < 2:
                continue
            fname = f"{fig}_{ename}_{cname}.png"
            jobs.append((plots.experiment_png, (reps, out / fname),
                         {"order": order, "units": scn.units,
                          "title": f"{fig.upper()}-style: {ename}, condition {cname}"}))
            md += [f"![{fig} {cname}]({fname})", ""]
    return md


def learned_figure(results, scn, out: Path, jobs: list) -> list[str]:
    """The learned-compensation figure's section; its drawing is appended to ``jobs``."""
    if "pulse" not in scn.experiments:
        return []
    entries = []
    a0, b0 = scn.plant.edges
    best = best_nn(results, scn)
    for comp, cname in [(best, c) for c in scn.conditions] + [(PAPER, "nominal")]:
        res = _pick(results, cname, "pulse", comp)
        if res is None or cname not in scn.conditions:
            continue
        c = scn.compensators[comp].bias_value(Context(scn.plant, scn.lead, scn.plant.ts))
        keep = res.t >= res.t[-1] - 4.0
        wnn = res.diag[keep, 0] - c
        w = res.r[keep] + wnn
        off = scn.conditions[cname].offset
        entries.append({"label": f"{comp}, {cname}", "w": w, "wnn": wnn, "a": a0 + off,
                        "b": b0 + off, "c": c, "compensator": comp})
    if not entries:
        return []
    jobs.append((plots.learned_png, (entries, out / "learned_compensation.png"),
                 {"title": "Learned compensation vs the true modified inverse (pulse, seed 0)",
                  "units": scn.units}))
    return ["## Learned compensation w_NN against w", "",
            "w_NN (relative to the kept constant bias) against NN2's input w = r + w_NN over "
            "the last 4 s of the pulse run, with the true modified inverse of eq. (7) for "
            "the shifted zone. Only the neighbourhood of w = 0 matters for the steady state: "
            "there the learned value must equal b - c (w > 0) or a - c (w < 0).", "",
            "![learned compensation](learned_compensation.png)", ""]


def diagnosis_section(diag: list[dict], out: Path) -> list[str]:
    """The sign diagnosis of law (15) (:func:`nnbc.studies.divergence.sign_diagnosis`'s
    results): ``diagnosis_weights.png`` and the markdown section."""
    rows, traces = [], []
    duration = diag[0]["duration"] if diag else 60.0
    for d in diag:
        dv = (f"diverged at {d['fault_time']:.3g} s ({d['cause']})" if d["diverged"]
              else "no")
        rows.append(f"| {d['name']} | {err(d['rms_E_first'], 4)} | "
                    f"{err(d['rms_E_last'], 4)} | {num(d['W'][0])} | "
                    f"{num(d['W'].max())} | {num(d['Wi'].max())} | {dv} |")
        traces.append({"label": f"{d['name']}, nominal, seed 0", "t": d["t"], "r": d["r"],
                       "tau_hat": d["tau_hat"], "tw": d["tw"], "W": d["W"], "Wi": d["Wi"]})
    plots.weight_trace_figure(traces, out / "diagnosis_weights.png",
                              title=f"Law (15) sign diagnosis, {duration:g} s repeated pulse")
    return ["## Diagnosis of the printed tuning laws", "",
            "With tau_hat = W^T sigma, law (15) dW/dt = -S sigma E - k1 S W with "
            "E = r - tau_hat is gradient *ascent* on E^2/2 (dE/dW = -sigma): along the "
            "law dE/dt = +S |sigma|^2 E + ..., so |E| grows and tau_hat runs away from r. "
            "With NN1 modelling the saturation part, tau_hat = x - W^T sigma (`nn-sat`), "
            "the same law is gradient descent and E is driven to zero. Neither E carries "
            "information about the true dead zone (tau is never measured), so neither "
            "variant can learn the inverse: see the table of results.", "",
            "| variant | RMS E, first 8 s | RMS E, last 8 s | ‖W‖ at start | max ‖W‖ | "
            "max ‖Wi‖ | diverged |", "|---|---|---|---|---|---|---|", *rows, "",
            "![diagnosis](diagnosis_weights.png)", ""]


def targets_table(results, scn) -> list[str]:
    """The targets for the best NN variant, against the baselines."""
    if "pulse" not in scn.experiments:
        return []
    best = best_nn(results, scn)
    lines = ["## Targets (best variant of the paper's NN: `%s`, lowest mean pulse sse; "
             "nn-zone, the zone-learning network, is a separate design: its rows are "
             "among the others)" % best, "",
             "Mean over seeds of the pulse steady-state error (sse_mean) and IAE; target: "
             "sse at most 1/5 of constant-bias, IAE within 1.5x of oracle-inverse.", "",
             "| condition | compensator | seeds | sse_mean | sse / constant-bias | IAE | "
             "IAE / oracle |", "|---|---|---|---|---|---|---|"]
    for cname in scn.conditions:
        base, _ = _mean(results, cname, "pulse", BASE, "sse_mean")
        orc, _ = _mean(results, cname, "pulse", ORACLE, "iae")
        for comp in scn.compensators:
            sse, n = _mean(results, cname, "pulse", comp, "sse_mean")
            iae, _ = _mean(results, cname, "pulse", comp, "iae")
            if sse is None:
                lines.append(f"| {cname} | {comp} | 0 | - | - | - | - |")
                continue
            rs = num(sse / base) if base else "-"
            ri = num(iae / orc) if orc else "-"
            mark = " **(best paper-NN variant)**" if comp == best else ""
            lines.append(f"| {cname} | {comp}{mark} | {n} | {err(sse)} | {rs} | {err(iae, 4)} | "
                         f"{ri} |")
    return lines + [""]


def long_summary(plan, seeds, duration, results, elapsed) -> tuple[list[str], list[dict]]:
    """Markdown table and records of the divergence check from its runs (plan order)."""
    done = iter([r for group in results for r in group])
    recs = []
    comps = list(dict.fromkeys(c for c, _ in plan))
    lines = [f"## Divergence check: {duration:g} s repeated pulse train, {seeds} seeds", "",
             f"The 8 s experiments above end before a slow drift of the weights shows: "
             f"this check runs {', '.join(f'`{c}`' for c in comps)} (the conditions "
             f"below) for {duration:g} s. A law that keeps its 8 s runs (0 diverged in the "
             "table above) can still diverge here; compensators not listed are not "
             "checked here (docs/robustness.md has 10-minute flights of the others).", "",
             "| compensator | condition | runs | diverged | cause: divergence times [s] | "
             "mean sse_mean | max sse_mean | mean IAE |", "|---|---|---|---|---|---|---|---|"]

    for comp_name, cname in plan:
        res_list = [next(done) for _ in range(seeds)]
        div = [r for r in res_list if r.diverged]
        ok = [r for r in res_list if not r.diverged]
        sse = [r.metrics["sse_mean"] for r in ok if r.metrics.get("sse_mean") is not None]
        iae = [r.metrics["iae"] for r in ok]
        by_cause: dict = {}
        for r in div:
            by_cause.setdefault(r.cause, []).append(r.fault_time)
        causes = "; ".join(f"{c}: " + ", ".join(num(x) for x in sorted(ts))
                           for c, ts in sorted(by_cause.items()))
        lines.append(f"| {comp_name} | {cname} | {len(res_list)} | {len(div)} | "
                     f"{causes or '-'} | {err(float(np.mean(sse)) if sse else None)} | "
                     f"{err(float(np.max(sse)) if sse else None)} | "
                     f"{err(float(np.mean(iae)) if iae else None, 4)} |")
        for r in res_list:
            recs.append({"compensator": comp_name, "condition": cname, "seed": r.meta["seed"],
                         "diverged": r.diverged, "fault_time": r.fault_time,
                         "cause": r.cause, **r.metrics})
    lines += ["", f"({len(recs)} runs of {duration:g} s, {elapsed:.1f} s wall time with the "
                  "figures drawn alongside.)", ""]
    return lines, recs


def write_long_check(recs: list[dict], out: Path) -> None:
    """``long_check.json``: one record per run of the divergence check."""
    from nnbc.fileio import atomic_write_text, to_json
    from nnbc.sim.results import clean_value

    atomic_write_text(out / "long_check.json", to_json(
        [{k: clean_value(v) for k, v in r.items()} for r in recs], indent=1) + "\n")


def nn_sections(results, scn, out_dir, jobs: list) -> list[str]:
    """Markdown of the NN comparison (targets table, Fig. 5/6-style figures, the learned
    compensation) for a scenario with variants of the paper's NN (else ``[]``); the
    figures are appended to ``jobs`` (:func:`nnbc.parallel.run_jobs`)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not any(isinstance(c, NNPaper) for c in scn.compensators.values()):
        return []
    md = targets_table(results, scn)
    if PAPER in scn.compensators and BASE in scn.compensators:
        md += paper_figures(results, scn, out, jobs)
    if PAPER in scn.compensators:
        md += learned_figure(results, scn, out, jobs)
    return md
