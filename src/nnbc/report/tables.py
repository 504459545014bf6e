"""Tables and the markdown report of a scenario run: metrics.csv, metrics.json, report.md
and one figure per condition x experiment."""

from __future__ import annotations

import csv
import io
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from nnbc.fileio import atomic_write_text, to_json
from nnbc.report import plots
from nnbc.report.fmt import NOISE_FLOOR, pm
from nnbc.scenario.units import Units
from nnbc.sim.metrics import ESTIMATE_NAMES, IDENTIFIED_NAMES, METRIC_NAMES
from nnbc.sim.results import clean_value as _clean

RECORD_KEYS = (("scenario", "condition", "reference", "compensator", "seed", "offset",
               "diverged", "fault_time", "cause") + METRIC_NAMES + ESTIMATE_NAMES
               + IDENTIFIED_NAMES)


def records(results) -> list[dict]:
    """One JSON-ready record per result, the standard keys first."""
    out = []
    for res in results:
        rec = res.record()
        keys = list(RECORD_KEYS) + [k for k in rec if k not in RECORD_KEYS]
        out.append({k: _clean(rec.get(k)) for k in keys})
    return out


def metrics_csv(recs) -> str:
    """``metrics.csv`` of ``recs`` (the header alone for no records)."""
    return table_csv(recs, None if recs else list(RECORD_KEYS))


def table_csv(recs, keys=None) -> str:
    """CSV text of a list of flat records (None as an empty cell); columns: ``keys`` or
    those of the first record."""
    keys = keys or (list(recs[0].keys()) if recs else [])
    if not keys:
        return ""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    for r in recs:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
    return buf.getvalue()


def md_cell(v) -> str:
    """A markdown table cell: ``|`` escaped, line breaks flattened, None and non-finite
    numbers as ``-`` (never a literal ``nan``)."""
    if v is None:
        return "-"
    if isinstance(v, (float, np.floating)) and not math.isfinite(float(v)):
        return "-"
    s = " ".join(str(v).split())
    return s.replace("|", "\\|") if s else "-"


def md_table(head, rows) -> list[str]:
    """Lines of a GitHub/CommonMark-extension pipe table (every cell through
    :func:`md_cell`, so a ``|e|`` header does not split a column)."""
    lines = ["| " + " | ".join(md_cell(h) for h in head) + " |",
             "|" + "---|" * len(head)]
    for r in rows:
        if len(r) != len(head):
            raise ValueError(f"md_table: row of {len(r)} cells under {len(head)} columns")
        lines.append("| " + " | ".join(md_cell(c) for c in r) + " |")
    return lines


SUMMARY_METRICS = ("iae", "rms_error", "sse_mean", "sse_pos", "sse_neg", "sse_zero")


def summarize(recs, metrics=SUMMARY_METRICS + ("max_abs_error", "tv_command")):
    """Mean and standard deviation over seeds per (condition, reference, compensator)."""
    groups = defaultdict(list)
    for r in recs:
        groups[(r["condition"], r["reference"], r["compensator"])].append(r)
    rows = []
    for (c, e, p), rs in groups.items():
        row = {"condition": c, "reference": e, "compensator": p, "runs": len(rs),
               "diverged": sum(bool(r["diverged"]) for r in rs)}
        for m in metrics:
            vals = [r[m] for r in rs if r[m] is not None and not r["diverged"]]
            row[m] = float(np.mean(vals)) if vals else None
            row[m + "_std"] = float(np.std(vals)) if len(vals) > 1 else (0.0 if vals else None)
        rows.append(row)
    return rows


def _fmt(v, std=None):
    """A summary cell: 4 significant figures, errors below 1e-9 as ``<1e-9``, the std
    only where the seeds differ (:func:`nnbc.report.fmt.pm`)."""
    return pm(v, std, sig=4, floor=NOISE_FLOOR)


def _scaled(v, k):
    return None if v is None else v * k


def summary_table(rows, metrics=SUMMARY_METRICS, units=None) -> str:
    """Markdown table of :func:`summarize` rows; values in the display ``units``
    (:class:`nnbc.scenario.units.Units`, a scenario's ``[units]``; default: model units)."""
    u = units or Units()
    head = ["condition", "reference", "compensator", "runs", "diverged"] + list(metrics)
    body = []
    for r in rows:
        cells = [r["condition"], r["reference"], r["compensator"], str(r["runs"]),
                 str(r["diverged"])]
        cells += [_fmt(_scaled(r[m], u.scale_of(m)),
                       _scaled(r.get(m + "_std"), u.scale_of(m)) if r["runs"] > 1 else None)
                  for m in metrics]
        body.append(cells)
    return "\n".join(md_table(head, body))


def text_table(rows, metrics=SUMMARY_METRICS, units=None) -> str:
    """Plain-text version of the summary for the terminal (values in ``units``, as
    :func:`summary_table`)."""
    u = units or Units()
    head = ["condition", "reference", "compensator", "runs", "div"] + list(metrics)
    body = [[r["condition"], r["reference"], r["compensator"], str(r["runs"]),
             str(r["diverged"])] + [_fmt(_scaled(r[m], u.scale_of(m))) for m in metrics]
            for r in rows]
    widths = [max(len(x) for x in col) for col in zip(head, *body, strict=True)]
    fmt = "  ".join("{:<%d}" % w for w in widths)
    return "\n".join([fmt.format(*head)] + [fmt.format(*b) for b in body])


def write_outputs(results, out_dir, scn, extra_sections=None, pool=None,
                  wait: bool = True) -> dict:
    """Write figures, metrics.csv, metrics.json and report.md into ``out_dir``; returns
    the summary rows.  Every file is written atomically; figures first (drawn on ``pool``
    if given; ``wait=False``: left to finish on it, see
    :meth:`~nnbc.parallel.Pool.wait`), the report last."""
    from nnbc.parallel import run_jobs

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    recs = records(results)
    rows = summarize(recs)
    order = list(scn.compensators)
    figs, jobs = [], []
    for cond_name in scn.conditions:
        for ename in scn.experiments:
            reps = [r for r in results if r.meta["condition"] == cond_name
                    and r.meta["reference"] == ename and r.meta["seed"] == 0]
            if not reps:
                continue
            fname = f"{cond_name}_{ename}.png"
            cond = scn.conditions[cond_name]
            extra = "".join(f", {k} = {v:g}" if isinstance(v, (int, float)) else f", {k} = {v}"
                            for k, v in cond.values.items() if k != "offset")
            jobs.append((plots.experiment_png, (reps, out / fname),
                         {"order": order, "units": scn.units,
                          "title": f"{ename} reference, condition {cond_name} (true zone "
                                   f"shifted by {cond.offset * scn.units.command_scale:+g} "
                                   f"{scn.units.command}{extra})"}))
            figs.append((cond_name, ename, fname))
    run_jobs(jobs, pool, wait=wait)
    atomic_write_text(out / "metrics.csv", metrics_csv(recs))
    atomic_write_text(out / "metrics.json", to_json(recs, indent=1) + "\n")
    md = [f"# nnbc report: scenario `{scn.name}`", "",
          f"Source: `{scn.source}`. Plant: `{scn.plant.name}`, dead zone "
          f"[{scn.plant.edges[0]:.4f}, {scn.plant.edges[1]:.4f}], Ts = {scn.plant.ts:g} s. "
          f"Lead: K = {scn.lead.K:.4g}, zero {scn.lead.fz:.3g} Hz, pole {scn.lead.fp:.3g} Hz.",
          "",
          "Mean over seeds (± standard deviation where a compensator has several seeds and "
          "they differ: a deterministic compensator's identical runs print no ± part); "
          "4 significant figures, `<1e-9`: an error below 1e-9 (solver rounding); "
          f"IAE in {scn.units.iae}, errors in {scn.units.position}; "
          "sse = mean |error| over the last 10 % "
          "of each plateau (pos / neg / zero: plateaus at positive / negative / zero reference; "
          "`-`: no such plateau or every run diverged). "
          "Every run is in `metrics.csv` / `metrics.json`.", "",
          summary_table(rows, units=scn.units), ""]
    for section in extra_sections or []:
        md += [section, ""]
    for cond_name, ename, fname in figs:
        md += [f"## {ename}, condition {cond_name}", "", f"![{cond_name} {ename}]({fname})", ""]
    atomic_write_text(out / "report.md", "\n".join(md))
    return rows
