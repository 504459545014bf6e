"""Figures: the paper-style experiment figure, the Bode plot, the learned compensation and
the sign diagnosis.

Every helper returns its :class:`matplotlib.figure.Figure` (so it shows in a notebook)
and writes a PNG atomically when given a ``path``.  Figures are made with
``matplotlib.figure.Figure`` (no pyplot state, no backend switch at import: the caller's
backend is left alone).

Units: the model is normalised (docs/model.md): positions and errors are in LVDT units
(the reference 1.0 is the full-stroke pulse of the paper), commands in EHSV command
units (the dead zone is [0.6447, 0.7445] of them), time in seconds.
"""

from __future__ import annotations

import numpy as np

from nnbc.fileio import atomic_path
from nnbc.scenario.units import Units

#: One colour per built-in compensator, in the registry's order (:func:`color_of`):
#: constant-bias red, lead-integral blue, lead-integral-gated cyan, oracle-inverse grey,
#: adaptive-inverse orange, nn-paper purple, nn-sat pink, nn-selmic-lewis olive,
#: nn-tracking brown, nn-tracking-sigma green, nn-zone black.
COLORS = ["tab:red", "tab:blue", "tab:cyan", "tab:gray", "tab:orange", "tab:purple",
          "tab:pink", "tab:olive", "tab:brown", "tab:green", "k"]

POS = "position y [LVDT units]"
ERR = "error e = ref - y [LVDT units]"
CMD = "EHSV command u [command units]"
TIME = "time [s]"


#: The reference's line in every figure: dashed grey (black is nn-zone's colour).
REF_STYLE = {"color": "0.45", "ls": "--"}


def color_of(name: str, order: list[str] | None = None) -> str:
    """One colour per compensator, the same in every figure and report of nnbc: its place
    in the registry (:data:`nnbc.compensators.COMPENSATORS`, the order of
    :data:`~nnbc.compensators.BUILT_IN`; 11 distinct colours for the 11 built-in ones).
    A name outside the registry takes the colours after those, by its place in
    ``order``."""
    from nnbc.compensators import COMPENSATORS

    names = list(COMPENSATORS)
    if name in names:
        return COLORS[names.index(name) % len(COLORS)]
    if order is not None and name in order:
        return COLORS[(len(names) + order.index(name)) % len(COLORS)]
    return "0.3"


def envelope(t, y, n: int = 2500):
    """At most ``2 n`` points of ``(t, y)`` that keep what a plot shows: the minimum and
    the maximum of each of ``n`` equal buckets, in time order (a 5 kHz chatter stays
    visible as a band; stride decimation would alias it away)."""
    t = np.asarray(t)
    y = np.asarray(y)
    m = len(y)
    if m <= 2 * n:
        return t, y
    size = m // n
    k = size * n
    yb = y[:k].reshape(n, size)
    base = np.arange(n) * size
    imin = base + np.argmin(yb, axis=1)
    imax = base + np.argmax(yb, axis=1)
    idx = np.sort(np.concatenate([imin, imax, np.arange(k, m)]))
    return t[idx], y[idx]


def band(t, y, n: int = 600):
    """``(t_mid, lo, hi)`` of ``n`` equal buckets: the min/max envelope as a band."""
    t = np.asarray(t)
    y = np.asarray(y)
    m = len(y)
    n = max(1, min(n, m))
    size = m // n
    k = size * n
    yb = y[:k].reshape(n, size)
    tb = t[:k].reshape(n, size)
    return tb.mean(axis=1), yb.min(axis=1), yb.max(axis=1)


def new_figure(**kw):
    """A :class:`~matplotlib.figure.Figure` with constrained layout (no pyplot)."""
    from matplotlib.figure import Figure

    kw.setdefault("layout", "constrained")
    return Figure(**kw)


def savefig(fig, path, dpi: int = 110) -> None:
    """Write ``fig`` as a PNG to ``path`` atomically."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")


def _finish(fig, path):
    if path is not None:
        savefig(fig, path)
    return fig


#: The smallest |error| the log-scale error panel shows [LVDT units].
ABS_FLOOR = 1e-6


def zoom_floor(results) -> float:
    """The smallest steady-state error of the runs that did not diverge (the bottom of
    the log-scale error panel is a fiftieth of it, at least :data:`ABS_FLOOR`)."""
    vals = []
    for r in results:
        if r.diverged:
            continue
        for k in ("sse_pos", "sse_neg", "sse_mean", "sse_zero"):
            v = r.metrics.get(k)
            if v is not None and np.isfinite(v) and v > 0:
                vals.append(abs(v))
    return float(min(vals, default=1e-3))


#: Panels of a many-compensator experiment figure: at most this many compensators per
#: column (plus the constant-bias baseline, drawn thin in every column).
MAX_LINES = 4

#: The columns of a many-compensator figure, by family (names not listed go to the last
#: column whose prefix rule matches: ``nn-`` names after the paper's laws, others first).
FAMILIES = (
    ("classical and model-based", ("constant-bias", "lead-integral", "lead-integral-gated",
                                   "oracle-inverse", "adaptive-inverse")),
    ("NN laws as printed and variants", ("nn-paper", "nn-sat", "nn-selmic-lewis")),
    ("corrected and new NN", ("nn-tracking", "nn-tracking-sigma", "nn-zone")),
)

#: The baseline every column of a many-compensator figure repeats.
BASELINE = "constant-bias"


def _columns(names: list[str], max_lines: int) -> list[tuple[str, list[str]]]:
    """Compensator names in columns of at most ``max_lines`` (besides the baseline), by
    :data:`FAMILIES`; a single column when everything fits."""
    if len(names) <= max_lines + (BASELINE in names):
        return [("", list(names))]
    groups: list[tuple[str, list[str]]] = [(title, []) for title, _ in FAMILIES]
    for n in names:
        if n == BASELINE:
            continue
        for i, (_, members) in enumerate(FAMILIES):
            if n in members:
                groups[i][1].append(n)
                break
        else:
            groups[2 if n.startswith("nn-") else 0][1].append(n)
    cols = []
    for title, members in groups:
        chunks = [members[i:i + max_lines] for i in range(0, len(members), max_lines)]
        for j, chunk in enumerate(chunks):
            cols.append((title + (f" ({j + 1})" if len(chunks) > 1 else ""), chunk))
    return [c for c in cols if c[1]]


#: Line styles within one column, so lines of similar colour still differ.
_STYLES = ("-", "--", "-.", ":")


def experiment_figure(results, path=None, title: str = "", order=None, units=None,
                      max_lines: int = MAX_LINES):
    """Reference and positions, error, |error| on a log scale (the steady states),
    EHSV command and compensation ``u - r`` (paper Figs. 5-6); one line per compensator
    (its representative seed).

    With more than ``max_lines`` compensators the figure becomes small multiples: one
    column per family of :data:`FAMILIES` (at most ``max_lines`` lines each, each its
    own line style), the constant-bias baseline drawn thin and grey-red in every column
    so the columns compare, shared axes per row; each column has its legend on top.

    Parameters
    ----------
    results : list of SimResult
    path : path, optional
        Where to write the PNG.
    title : str
    order : list of str, optional
        Compensator order (fixes the colours).
    units : Units, optional
        Display units (:class:`nnbc.scenario.units.Units`, a scenario's ``[units]``);
        default: LVDT units, command units, seconds.
    max_lines : int
        Most compensators per column.

    Returns
    -------
    matplotlib.figure.Figure
    """
    u = units or Units()
    order = order or [r.meta["compensator"] for r in results]
    by_name = {r.meta["compensator"]: r for r in results}
    cols = _columns(list(by_name), max_lines)
    ncol = len(cols)
    fig = new_figure(figsize=(11 if ncol == 1 else 5.6 * ncol + 1.0, 11))
    ax = fig.subplots(5, ncol, sharex=True, sharey="row", squeeze=False,
                      gridspec_kw={"height_ratios": [3, 1.5, 1.5, 1.5, 1.5]})
    ref = results[0]
    ps, cs, ts = u.position_scale, u.command_scale, u.time_scale
    tref = ref.t * ts
    for j, (ctitle, names) in enumerate(cols):
        a = ax[:, j]
        a[0].plot(*envelope(tref, ref.ref * ps), lw=1.2, label="reference", **REF_STYLE)
        draw = list(names)
        if ncol > 1 and BASELINE in by_name:
            draw = [BASELINE] + draw
        for k, name in enumerate(draw):
            res = by_name[name]
            base = ncol > 1 and name == BASELINE
            c = "#d9a0a0" if base else color_of(name, order)
            ls = "-" if base or ncol == 1 else _STYLES[(k - (BASELINE in draw)) % len(_STYLES)]
            lw = 0.8 if base else 1.1
            lab = name + (" (baseline)" if base else "")
            lab += f" (diverged at {res.fault_time:.3g} s)" if res.diverged else ""
            tt = res.t * ts
            a[0].plot(*envelope(tt, res.y * ps), color=c, ls=ls, lw=lw, label=lab)
            a[1].plot(*envelope(tt, res.error * ps), color=c, ls=ls, lw=0.9 * lw)
            ta, aa = envelope(tt, np.abs(res.error) * ps)
            a[2].semilogy(ta, np.maximum(aa, ABS_FLOOR * ps), color=c, ls=ls, lw=0.9 * lw)
            a[3].plot(*envelope(tt, res.u * cs), color=c, ls=ls, lw=0.7 * lw)
            a[4].plot(*envelope(tt, res.diag[:, 0] * cs), color=c, ls=ls, lw=0.9 * lw)
        if ncol > 1:
            a[0].set_title(ctitle, fontsize=10)
            a[0].legend(loc="lower center", bbox_to_anchor=(0.5, 1.08), ncols=2, fontsize=8,
                        frameon=False)
        a[4].set_xlabel(u.t())
    lo, hi = float(np.min(ref.ref)) * ps, float(np.max(ref.ref)) * ps
    pad = 0.2 * (hi - lo) + 0.05 * ps
    ax[0, 0].set_ylim(lo - pad, hi + pad)
    ax[0, 0].set_ylabel(u.pos("position y"))
    ax[1, 0].set_ylabel(f"error e\n[{u.position}]")
    span = 1.1 * (hi - lo + 0.1 * ps)
    ax[1, 0].set_ylim(-span, span)
    # |e| on a log scale: the steady states of every compensator (1e-4 to 1e-2) are
    # visible at once, whatever the worst one's transient (a linear zoom showed only the
    # scale of the largest steady error)
    ax[2, 0].set_ylim(max(ABS_FLOOR, 0.02 * zoom_floor(results)) * ps, 2.0 * ps)
    ax[2, 0].set_ylabel(f"|error|, log scale\n[{u.position}]")
    ax[3, 0].set_ylabel(f"EHSV command u\n[{u.command}]")
    ax[4, 0].set_ylabel(f"compensation u - r\n[{u.command}]")
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
    if ncol == 1:
        if title:
            ax[0, 0].set_title(title)
        fig.legend(*ax[0, 0].get_legend_handles_labels(), loc="outside right upper",
                   fontsize=8)
    elif title:
        fig.suptitle(title)
    return _finish(fig, path)


def bode_figure(plant, lead, path=None, extra=None, spec=None, title: str | None = None):
    """Bode plot of the plant linearised at x = 0, the lead, and the loop; returns the
    :class:`~matplotlib.figure.Figure` (written to ``path`` if given).

    The margins of the loop, from :func:`nnbc.model.lead.margins` (python-control), are
    marked: the gain crossover by a vertical line on both panels with the phase margin
    drawn on the phase panel from -180 deg to -180 + PM, and the phase crossover by a
    vertical line with the gain margin drawn on the magnitude panel from the loop's
    magnitude up to 0 dB.  ``spec``: ``(fc [Hz], pm [deg])`` asked of the design, put in
    the title (default: no spec).  ``title``: replaces the default title (plant, lead K,
    fz, fp, spec).  The markers' artists carry ``gid`` ``"pm"`` and ``"gm"`` and the
    numbers in their labels."""
    from nnbc.model.lead import margins

    P = plant.linearize()
    C = lead.tf(plant.ts)
    L = C * P if extra is None else C * P * extra
    m = margins(plant, lead, extra=extra)
    f = np.logspace(-1, np.log10(0.45 / plant.ts), 600)
    w = 2 * np.pi * f
    fig = new_figure(figsize=(8, 7))
    ax = fig.subplots(2, 1, sharex=True)
    loop_ph = None
    for sys, lab, ls in ((P, "plant P (x = 0)", "-"), (C, "lead C", "--"), (L, "loop C P", "-")):
        h = np.array([sys(np.exp(1j * wi * plant.ts)) for wi in w]).ravel()
        ph = np.degrees(np.unwrap(np.angle(h)))
        ax[0].semilogx(f, 20 * np.log10(np.abs(h)), ls, label=lab)
        ax[1].semilogx(f, ph, ls, label=lab)
        loop_ph = ph
    ax[0].axhline(0, color="k", lw=0.6)
    fc, pm = m["crossover_hz"], m["phase_margin_deg"]
    fpc, gm, gm_db = m["phase_crossover_hz"], m["gain_margin"], m["gain_margin_db"]
    if np.isfinite(fc) and np.isfinite(pm) and fc > 0:
        # the unwrapped loop phase may sit a multiple of 360 deg away from (-180, 180]:
        # draw the margin from the -180 deg line the curve crosses
        k = np.round((np.interp(np.log(fc), np.log(f), loop_ph) - (pm - 180.0)) / 360.0)
        base = -180.0 + 360.0 * k
        ax[1].axhline(base, color="k", lw=0.6)
        for a in ax:
            a.axvline(fc, color="tab:red", lw=0.8, ls=":")
        ax[1].plot([fc, fc], [base, base + pm], color="tab:red", lw=2.5, gid="pm",
                   label=f"PM = {pm:.4g} deg at {fc:.4g} Hz")
        ax[1].annotate(f"gain crossover {fc:.4g} Hz\nPM = {pm:.4g} deg", (fc, base + pm),
                       xytext=(6, 10), textcoords="offset points", ha="left",
                       fontsize=8, color="tab:red")
    else:
        ax[1].axhline(-180, color="k", lw=0.6)
    if np.isfinite(fpc) and np.isfinite(gm) and gm > 0 and fpc > 0:
        for a in ax:
            a.axvline(fpc, color="tab:purple", lw=0.8, ls=":")
        ax[0].plot([fpc, fpc], [-gm_db, 0.0], color="tab:purple", lw=2.5, gid="gm",
                   label=f"GM = {gm:.4g} ({gm_db:.3g} dB) at {fpc:.4g} Hz")
        ax[0].annotate(f"phase crossover {fpc:.4g} Hz\nGM = {gm:.4g} ({gm_db:.3g} dB)",
                       (fpc, -gm_db / 2), xytext=(8, 0), textcoords="offset points",
                       ha="left", va="center", fontsize=8, color="tab:purple")
    ax[0].set_ylabel("magnitude [dB]")
    ax[1].set_ylabel("phase [deg]")
    ax[1].set_xlabel("frequency [Hz]")
    ax[0].legend(fontsize=8, loc="lower left")
    ax[1].legend(fontsize=8, loc="lower left")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    if title is None:
        kind = "lead" if lead.wz < lead.wp else "lag"
        title = (f"plant {getattr(plant, 'name', '') or 'model'} (linearised at x = 0), "
                 f"{kind} K = {lead.K:.4g}, fz = {lead.fz:.4g} Hz, fp = {lead.fp:.4g} Hz")
        if spec is not None:
            title += f"\nspec: crossover {spec[0]:g} Hz, phase margin {spec[1]:g} deg"
        if extra is not None:
            title += " (loop with an extra term in series)"
    fig.suptitle(title, fontsize=10)
    return _finish(fig, path)


def learned_compensation_figure(entries, path=None, title: str = "", units=None):
    """Learned compensation ``w_NN`` against NN2's input ``w = r + w_NN`` (one panel per
    entry), next to the true modified inverse of the (possibly shifted) zone relative to
    the constant bias, eq. (7): ``b - c`` for ``w > 0``, ``a - c`` for ``w < 0``.

    ``entries``: list of dicts with keys ``label, w, wnn, a, b, c``; ``units``: display
    units (:class:`nnbc.scenario.units.Units`).  The axis labels are written once for the
    row (``supxlabel``/``supylabel``): one per panel overlapped its neighbours.  Returns
    the Figure."""
    u = units or Units()
    cs = u.command_scale
    fig = new_figure(figsize=(4.2 * len(entries), 4.4))
    axs = fig.subplots(1, len(entries), squeeze=False)
    # only the neighbourhood of w = 0 sets the steady state (the text of the report)
    lim = 0.2
    for ax, ent in zip(axs[0], entries, strict=True):
        ax.plot(np.asarray(ent["w"]) * cs, np.asarray(ent["wnn"]) * cs, ".", ms=1.5,
                alpha=0.4, color=color_of(ent.get("compensator", "")),
                label="learned w_NN (last 4 s)")
        ww = np.linspace(-lim, lim, 401)
        true = np.where(ww > 0, ent["b"] - ent["c"], ent["a"] - ent["c"])
        ax.plot(ww * cs, true * cs, "k-", lw=1.5, label="true modified inverse (7)")
        ax.set_xlim(-lim * cs, lim * cs)
        ax.xaxis.set_major_locator(_ticker().MaxNLocator(4, steps=[1, 2, 5, 10]))
        ax.set_title(ent["label"], fontsize=9)
        ax.grid(True, alpha=0.3)
    fig.supxlabel(f"NN2 input w = r + w_NN [{u.command}]  (|w| <= {lim * cs:g} shown)",
                  fontsize=9)
    fig.supylabel(f"w_NN = u - r - c [{u.command}]", fontsize=9)
    fig.legend(*axs[0, 0].get_legend_handles_labels(), loc="outside right center", ncols=1,
               fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return _finish(fig, path)


def _ticker():
    import matplotlib.ticker

    return matplotlib.ticker


def weight_trace_figure(traces, path=None, title: str = ""):
    """Sign diagnosis: the lead output r against NN1's tau_hat (symlog axis, so a runaway
    of 10^4 and the +-1 signals show together), |E| = |r - tau_hat| and the norms of the
    output weights over time, one column per variant.

    ``traces``: list of dicts with keys ``label, t, r, tau_hat, tw, W, Wi`` (``tw`` the
    times of the weight samples).  The network's signals are drawn in model command
    units (the units the weights see), whatever a scenario's ``[units]``.  Returns the
    Figure."""
    fig = new_figure(figsize=(5.5 * len(traces), 8))
    axs = fig.subplots(3, len(traces), sharex="col", squeeze=False)
    for j, tr in enumerate(traces):
        ax = axs[:, j]
        ax[0].plot(*envelope(tr["t"], tr["r"]), "k", lw=0.7, label="lead output r")
        ax[0].plot(*envelope(tr["t"], tr["tau_hat"]), "tab:red", lw=0.9,
                   label="NN1 estimate tau_hat")
        ax[0].set_yscale("symlog", linthresh=1.0)
        ax[0].set_ylabel("r, tau_hat [command units]\n(symlog, linear within ±1)")
        ax[0].set_title(tr["label"], fontsize=9)
        ax[1].semilogy(*envelope(tr["t"], np.abs(tr["r"] - tr["tau_hat"]) + 1e-12),
                       "tab:purple", lw=0.7, label="|E| = |r - tau_hat|")
        ax[1].set_ylabel("|E| = |r - tau_hat|\n[command units]")
        ax[2].semilogy(tr["tw"], tr["W"], "tab:red", label="||W|| (NN1)")
        ax[2].semilogy(tr["tw"], tr["Wi"], "tab:blue", label="||Wi|| (NN2)")
        ax[2].set_ylabel("weight norm")
        ax[2].set_xlabel(TIME)
        for a in ax:
            a.grid(True, alpha=0.3)
    handles, labels = [], []
    for a in axs[:, 0]:
        h, lab = a.get_legend_handles_labels()
        handles += h
        labels += lab
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return _finish(fig, path)


def experiment_png(results, path, **kw) -> None:
    """:func:`experiment_figure` written to ``path`` (a picklable job: returns nothing)."""
    experiment_figure(results, path, **kw)


def learned_png(entries, path, **kw) -> None:
    """:func:`learned_compensation_figure` written to ``path`` (returns nothing)."""
    learned_compensation_figure(entries, path, **kw)
