"""Figures of an identification: measured vs simulated output, overview plus zoom."""

from __future__ import annotations

import math

import numpy as np

#: The unit an axis states when ``--units`` gave none: the record's own.
DATA_UNITS = "data units"


def unit_of(unit: str | None) -> str:
    """``unit``, or :data:`DATA_UNITS` when none was given."""
    return unit if unit else DATA_UNITS


def _label(name: str, unit: str | None) -> str:
    return f"{name} [{unit_of(unit)}]"


def zoom_window(n: int, start: int) -> tuple[int, int]:
    """Samples ``[lo, hi)`` of the zoom: 5 % of the record (at least 200, at most 2000
    samples) from ``start``, kept inside the record."""
    w = int(min(max(200, 0.05 * n), 2000, n))
    lo = max(0, min(start, n - w))
    return lo, lo + w


#: Colours of the data roles in the overview's background bands.
ROLE_COLOURS = {"estimation": "#e8f0fa", "held back": "#fdf1dc", "validation": "#e9f6e9"}


def fit_figure(result, input_name: str = "input", output_name: str = "output",
               units=(None, None), title: str | None = None, path=None, heldback=None):
    """Measured and simulated output of every scored segment (estimation, then
    validation), the residual below, and a zoom (output and input) at the start of the
    validation data (or of the estimation data without validation).

    Parameters
    ----------
    result : nnbc.identify.IdentResult
    input_name, output_name : str
        Column names for the axis labels.
    units : (str or None, str or None)
        Units of input and output (``None``: the axes say ``[data units]``).
    title : str, optional
    path : path-like, optional
        Also write the figure as PNG (atomically) there.
    heldback : (str, int), optional
        ``(source, first sample)`` of the estimation record's tail a search held back
        (marked as its own band: estimation / held back / validation).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    ts = result.model.ts
    segs = result.segments
    tunit = "s" if ts != 1.0 else "samples"
    t_parts, y_parts, yh_parts, u_parts, bounds = [], [], [], [], []
    k = 0
    for s in segs:
        n = s.y.size
        t_parts.append((k + np.arange(n)) * ts)
        y_parts.append(s.y)
        yh_parts.append(s.yhat)
        u_parts.append(s.u)
        bounds.append((k, s))
        k += n
    t = np.concatenate(t_parts)
    y = np.concatenate(y_parts)
    yh = np.concatenate(yh_parts)
    u = np.concatenate(u_parts)
    ylab = _label(output_name, units[1])
    ulab = _label(input_name, units[0])

    fig = Figure(figsize=(9, 8.4), layout="constrained")
    gs = fig.add_gridspec(4, 1, height_ratios=[2, 1, 2, 1])
    ax1 = fig.add_subplot(gs[0])
    ax2 = fig.add_subplot(gs[1], sharex=ax1)
    ax3 = fig.add_subplot(gs[2])
    ax4 = fig.add_subplot(gs[3], sharex=ax3)
    lw = 0.8 if t.size < 5000 else 0.4
    ax1.plot(t, y, color="0.3", lw=lw, label="measured")
    ax1.plot(t, yh, color="C3", lw=lw, ls="--", label="simulated model")
    ax2.plot(t, y - yh, color="C0", lw=lw * 0.8)
    # the split: a background band per role (estimation, held back, validation)
    for k0, s in bounds:
        n = s.y.size
        pieces = [(k0, k0 + n, s.role)]
        if heldback is not None and s.role == "estimation" and s.source == heldback[0] \
                and 0 < heldback[1] - s.start < n:
            cut = k0 + heldback[1] - s.start
            pieces = [(k0, cut, "estimation"), (cut, k0 + n, "held back")]
        for a, b, role in pieces:
            for ax in (ax1, ax2):
                ax.axvspan(a * ts, b * ts, color=ROLE_COLOURS[role], lw=0, zorder=0)
                ax.axvline(a * ts, color="k", lw=0.6, ls=":")
            lab = {"estimation": "est.", "held back": "held back", "validation": "val."}[role]
            fit_txt = f": fit {s.fit:.1f} %" if role != "held back" else " (search)"
            # the held-back band's label inside the panel, below the top edge: a short
            # tail would otherwise put it over the validation label
            inside = role == "held back"
            ax1.text(a * ts, 0.985 if inside else 1.0, f" {lab}{fit_txt}",
                     transform=ax1.get_xaxis_transform(), va="top" if inside else "bottom",
                     ha="left", fontsize=7)
    ax1.set_ylabel(ylab)
    ax2.set_ylabel(_label(f"{output_name} residual", units[1]))
    ax2.set_xlabel(f"time [{tunit}] (segments one after another)")

    val = [(k0, s) for k0, s in bounds if s.role == "validation"]
    k0, s = val[0] if val else bounds[0]
    lo, hi = zoom_window(t.size, k0)
    ax3.plot(t[lo:hi], y[lo:hi], color="0.3", lw=1.0, label="measured")
    ax3.plot(t[lo:hi], yh[lo:hi], color="C3", lw=1.0, ls="--", label="simulated model")
    ax3.set_ylabel(ylab)
    first = lo - k0 + s.start
    # name what the zoom shows: the role(s) of the samples in the window
    roles = []
    for kb, sb in bounds:
        if kb < hi and kb + sb.y.size > lo and sb.role not in roles:
            roles.append(sb.role)
    import os

    src = os.path.basename(s.source)
    what = " and ".join(f"{r} data" for r in roles)
    init = f"; initial state: {s.init}" if s.role == "validation" and s.init else ""
    ax3.set_title(f"zoom on the {what}: samples {first}-{first + hi - lo - 1} of {src}"
                  f"{init}", fontsize=8)
    # one legend for both output panels, outside the axes: inside, it covered the
    # largest peaks of the record
    fig.legend(*ax1.get_legend_handles_labels(), loc="outside lower center", ncols=2,
               fontsize=8)
    ax4.plot(t[lo:hi], u[lo:hi], color="C2", lw=1.0)
    ax4.set_ylabel(ulab)
    ax4.set_xlabel(f"time [{tunit}]")
    fv = result.fit_val
    ax1.set_title(title or (f"{result.structure.label()}: fit {result.fit_est:.1f} % (est.)"
                            + (f", {fv:.1f} % (val.)" if math.isfinite(fv) else "")),
                  fontsize=10, pad=14)
    if path is not None:
        from nnbc.fileio import atomic_write_bytes

        atomic_write_bytes(path, figure_png(fig))
    return fig


def figure_png(fig, dpi: int = 110) -> bytes:
    """PNG bytes of a matplotlib figure."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def plot_fit(result, path=None, title: str | None = None, **kw) -> bytes:
    """PNG bytes of :func:`fit_figure` (written to ``path`` if given)."""
    data = figure_png(fit_figure(result, title=title, **kw))
    if path is not None:
        from nnbc.fileio import atomic_write_bytes

        atomic_write_bytes(path, data)
    return data
