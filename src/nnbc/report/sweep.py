"""Files of ``nnbc sweep``: ``runs.csv``, ``runs.parquet`` (with pyarrow), one figure per
swept parameter in ``plots/`` and ``sweep.json``, from the rows that
:func:`nnbc.studies.sweep.run_sweep` returns (:func:`nnbc.cli.sweep.sweep_and_write` runs
a sweep and writes them in one output transaction, carrying the resume state ``parts/``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nnbc.compensators import COMPENSATORS
from nnbc.fileio import atomic_path, atomic_write_text, to_json
from nnbc.report.plots import color_of, new_figure, savefig
from nnbc.report.tables import RECORD_KEYS, metrics_csv


def have_parquet() -> bool:
    """Whether pyarrow is installed (Parquet output)."""
    import importlib.util

    return importlib.util.find_spec("pyarrow") is not None


def table_rows(sw, rows: list[dict]) -> list[dict]:
    """Flat rows for the tables: run_id, swept values (by their dotted path), record."""
    keys = ["run_id"] + [p for p in sw.params if p != "seed"] + list(RECORD_KEYS) + ["error"]
    out = []
    for r in rows:
        flat = {k: None for k in keys}
        flat["run_id"] = r["run_id"]
        for p in sw.params:
            if p != "seed":
                flat[p] = r.get(f"param:{p}")
        for k, v in r.items():
            if k in ("run_id", "point", "case") or k.startswith("param:"):
                continue
            flat[k] = v
        if flat.get("seed") is None and "param:seed" in r:
            flat["seed"] = r["param:seed"]
        out.append(flat)
    return out


def write_outputs(sw, rows: list[dict], out, summary: dict) -> list[str]:
    """Write the tables, plots and ``sweep.json`` into ``out``; returns the names of what
    was written (``runs.parquet`` only when pyarrow is installed)."""
    out = Path(out)
    flat = table_rows(sw, rows)
    atomic_write_text(out / "runs.csv", metrics_csv(flat))
    written = ["runs.csv"]
    if have_parquet():
        import pyarrow as pa
        import pyarrow.parquet as pq

        cols = list(flat[0]) if flat else []
        table = pa.Table.from_pylist(flat, schema=None) if flat else pa.table({})
        if cols:
            table = table.select(cols)
        with atomic_path(out / "runs.parquet") as tmp:
            pq.write_table(table, tmp)
        written.append("runs.parquet")
    else:
        summary["parquet"] = "not written: pyarrow is not installed (pip install 'nnbc[sweep]')"
    figs = plot_summary(sw, flat, out / "plots")
    if figs:
        written.append("plots/")
    atomic_write_text(out / "sweep.md", summary_md(sw, flat, summary,
                                                  [f.name for f in figs]))
    written.append("sweep.md")
    info = {k: v for k, v in summary.items() if k != "rows"}
    info["spec"] = {"base": sw.base_name, "sampling": sw.sampling, "parameters": sw.params,
                    "select": sw.select}
    atomic_write_text(out / "sweep.json", to_json(info, indent=2, default=str) + "\n")
    written.append("sweep.json")
    return written


#: Units of the metrics on the sweep plots' axes (docs/model.md: normalised units).
UNITS = {"iae": "LVDT units · s", "ise": "LVDT units² · s", "rms_error": "LVDT units",
         "max_abs_error": "LVDT units", "sse_mean": "LVDT units", "sse_pos": "LVDT units",
         "sse_neg": "LVDT units", "sse_zero": "LVDT units", "rise_time": "s",
         "overshoot_pct": "%", "settling_time": "s", "rms_command": "command units",
         "tv_command": "command units"}


#: Units of swept scenario keys on the x axes, by the key's last part (docs/robustness.md,
#: docs/model.md).
PARAM_UNITS = {"offset": "command units", "a": "command units", "b": "command units",
               "u_min": "command units", "u_max": "command units",
               "hysteresis": "command units", "creep_rate": "command units/s",
               "amplitude": "LVDT units", "noise_std": "LVDT units",
               "quantization": "LVDT units", "spike_amplitude": "LVDT units",
               "duration": "s", "period": "s", "freq": "Hz", "fc": "Hz", "pm": "deg",
               "temperature": "degC", "temperature_end": "degC", "pressure": "relative",
               "pressure_step": "relative", "dropout_ms": "ms", "width_scale": "x identified"}


def metric_label(m: str) -> str:
    """An axis label for metric ``m`` with its unit."""
    return f"{m} [{UNITS[m]}]" if m in UNITS else m


def param_label(p: str) -> str:
    """The x-axis label of swept key ``p``: the dotted key and its unit, where known."""
    unit = PARAM_UNITS.get(p.rsplit(".", 1)[-1])
    return f"{p} [{unit}]" if unit else p


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


#: Line styles of the values of a second swept parameter (at most this many are split).
_DASHES = ("-", "--", ":", "-.")


def _split_parameter(sw, ok: list[dict], p: str):
    """The one other swept parameter whose values get a line each in ``p``'s figure: the
    only other non-seed parameter, if it has at most ``len(_DASHES)`` values; else None
    (the others are averaged over, as the title says)."""
    others = [q for q in sw.params if q not in (p, "seed")]
    if len(others) != 1:
        return None, []
    vals = sorted({r.get(others[0]) for r in ok}, key=lambda v: (str(type(v)), v))
    return (others[0], vals) if 1 < len(vals) <= len(_DASHES) else (None, [])


def _log_scale(values) -> bool:
    """A log axis for a metric whose positive values span more than two decades."""
    v = np.asarray([x for x in values if x is not None and x > 0], dtype=float)
    return len(v) > 1 and len(v) == len([x for x in values if x is not None]) \
        and v.max() / v.min() > 100


def parameter_figure(sw, flat: list[dict], p: str):
    """Metrics (rows) against swept parameter ``p`` per experiment (columns): one colour
    per compensator; with one other swept parameter of at most four values, one line
    style per value of it (mean and +-1 std band over seeds and conditions), else the
    mean and band over every other swept value too; a log axis where a metric spans more
    than two decades.  None if ``p`` has no numeric values or no run succeeded."""
    ok = [r for r in flat if not r.get("error")]
    exps = list(dict.fromkeys(r["reference"] for r in ok))
    comps = list(dict.fromkeys(r["compensator"] for r in ok))
    xs_all = [r[p] for r in ok]
    if not xs_all or not all(_number(x) for x in xs_all):
        return None
    metrics = [m for m in sw.metrics
               if any(r.get(m) is not None and not r["diverged"] for r in ok)]
    if not metrics:
        return None
    q, qvals = _split_parameter(sw, ok, p)
    splits = [(None, "-")] if q is None else list(zip(qvals, _DASHES, strict=False))
    # one colour per compensator, the same in every figure of nnbc (registry order)
    order = [n for n in COMPENSATORS if n in comps] + [c for c in comps if c not in COMPENSATORS]
    width = max(6.0, 4.4 * len(exps))
    fig = new_figure(figsize=(width, 2.6 * len(metrics) + 1.6))
    axes = fig.subplots(len(metrics), len(exps), squeeze=False, sharex=True)
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    for j, e in enumerate(exps):
        for i, m in enumerate(metrics):
            ax = axes[i, j]
            plotted = []
            for c in comps:
                col = color_of(c, order)
                for qv, dash in splits:
                    groups: dict = {}
                    for r in ok:
                        if r["reference"] == e and r["compensator"] == c and \
                                r.get(m) is not None and not r["diverged"] and \
                                (q is None or r.get(q) == qv):
                            groups.setdefault(r[p], []).append(r[m])
                    if not groups:
                        continue
                    x = np.array(sorted(groups))
                    mean = np.array([np.mean(groups[v]) for v in x])
                    std = np.array([np.std(groups[v]) for v in x])
                    ax.plot(x, mean, marker="o", ms=3, ls=dash, color=col,
                            label=c if dash == splits[0][1] else None)
                    ax.fill_between(x, mean - std, mean + std, color=col, alpha=0.12, lw=0)
                    plotted += list(mean)
            if _log_scale(plotted):
                ax.set_yscale("log")
            ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
            if i == len(metrics) - 1:
                ax.set_xlabel(param_label(p))
            if j == 0:
                ax.set_ylabel(metric_label(m))
            if i == 0:
                ax.set_title(f"experiment {e}", fontsize=9)
            ax.grid(alpha=0.3)
    handles, labels = {}, []
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in handles:
                handles[lab] = h
                labels.append(lab)
    if q is not None:  # the line styles: the other parameter's values
        for qv, dash in splits:
            handles[f"{q} = {qv}"] = Line2D([], [], color="0.3", ls=dash)
            labels.append(f"{q} = {qv}")
    if labels:
        fig.legend([handles[k] for k in labels], labels, loc="outside lower center",
                   ncols=max(1, min(len(labels), int(width / 1.6))), fontsize=8)
    over = "seeds" if q is not None else "seeds and the other parameters"
    fig.suptitle(f"{Path(sw.source).name}: {p}\nmean and ±1 std over {over}"
                 + (f"; line style: {q}" if q is not None else ""), fontsize=9)
    return fig


def summary_md(sw, flat: list[dict], summary: dict, figures: list[str]) -> str:
    """``sweep.md``: what was swept, how many runs failed or diverged, and per swept
    parameter a table of each compensator's mean metrics at each value (over seeds,
    conditions and the other parameters), with the figures."""
    from nnbc.report.fmt import err

    ok = [r for r in flat if not r.get("error")]
    failed = len(flat) - len(ok)
    diverged = sum(1 for r in ok if r.get("diverged"))
    lines = [f"# nnbc sweep: `{Path(sw.source).name}`", "",
             f"Base scenario `{sw.base_name}`, {sw.sampling} sampling; "
             f"{len(flat)} runs ({failed} failed, {diverged} diverged). Every run is in "
             "`runs.csv`; the numbers below are means over seeds, conditions and the "
             "other swept parameters (diverged runs left out). Units: "
             + ", ".join(f"{m} [{UNITS[m]}]" for m in sw.metrics if m in UNITS) + ".", ""]
    comps = list(dict.fromkeys(r["compensator"] for r in ok))
    for p in sw.params:
        if p == "seed":
            continue
        vals = sorted({r.get(p) for r in ok if _number(r.get(p))})
        if not vals:
            continue
        lines += [f"## {param_label(p)}", ""]
        for m in sw.metrics:
            head = f"| {m} | " + " | ".join(f"{p.rsplit('.', 1)[-1]} = {v:g}" for v in vals)
            lines += [head + " |", "|---|" + "---|" * len(vals)]
            for c in comps:
                cells = []
                for v in vals:
                    xs = [r[m] for r in ok if r["compensator"] == c and r.get(p) == v
                          and not r["diverged"] and r.get(m) is not None]
                    cells.append(err(float(np.mean(xs))) if xs else "-")
                lines.append(f"| {c} | " + " | ".join(cells) + " |")
            lines.append("")
        fig = f"{p.replace('/', '_')}.png"
        if fig in figures:
            lines += [f"![{p}](plots/{fig})", ""]
    return "\n".join(lines)


def plot_summary(sw, flat: list[dict], folder) -> list[Path]:
    """One figure per numeric swept parameter (not the seed) in ``folder``; returns the
    paths written."""
    written = []
    for p in sw.params:
        if p == "seed":
            continue
        fig = parameter_figure(sw, flat, p)
        if fig is None:
            continue
        path = Path(folder) / f"{p.replace('/', '_')}.png"
        savefig(fig, path, dpi=90)
        written.append(path)
    return written
