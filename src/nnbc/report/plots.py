"""Figures (matplotlib, Agg backend): the paper-style experiment figure and the Bode plot."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from nnbc.io import atomic_path  # noqa: E402

COLORS = ["tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown",
          "tab:pink", "tab:olive", "tab:cyan", "tab:gray"]


def color_of(name: str, order: list[str]) -> str:
    return COLORS[order.index(name) % len(COLORS)] if name in order else "k"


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


def savefig(fig, path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def experiment_figure(results, path, title: str = "", order=None) -> None:
    """Reference and positions overlaid, error and command panels (paper Figs. 5-6);
    one line per compensator (its representative seed); a fourth panel shows the
    compensation ``u - r`` (for the NN compensators, w_NN)."""
    order = order or [r.meta["compensator"] for r in results]
    fig, ax = plt.subplots(4, 1, figsize=(9, 9.5), sharex=True,
                           gridspec_kw={"height_ratios": [3, 1.5, 1.5, 1.5]})
    ref = results[0]
    ax[0].plot(*envelope(ref.t, ref.ref), "k--", lw=1.2, label="reference")
    for res in results:
        name = res.meta["compensator"]
        c = color_of(name, order)
        lab = name + (f" (diverged at {res.fault_time:.3g} s)" if res.diverged else "")
        ax[0].plot(*envelope(res.t, res.y), color=c, lw=1.1, label=lab)
        ax[1].plot(*envelope(res.t, res.error), color=c, lw=0.9)
        ax[2].plot(*envelope(res.t, res.u), color=c, lw=0.7)
        ax[3].plot(*envelope(res.t, res.diag[:, 0]), color=c, lw=0.9)
    ax[0].set_ylabel("position")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].set_ylabel("error")
    ax[2].set_ylabel("EHSV command u")
    ax[3].set_ylabel("compensation u - r")
    ax[3].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    if title:
        ax[0].set_title(title)
    fig.tight_layout()
    savefig(fig, path)


def bode_figure(plant, lead, path, extra=None) -> None:
    """Bode plot of the plant linearised at x = 0, the lead, and the loop."""
    P = plant.linearize()
    C = lead.tf(plant.ts)
    L = C * P if extra is None else C * P * extra
    f = np.logspace(-1, np.log10(0.45 / plant.ts), 600)
    w = 2 * np.pi * f
    fig, ax = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for sys, lab, ls in ((P, "plant P (x = 0)", "-"), (C, "lead C", "--"), (L, "loop C P", "-")):
        h = np.array([sys(np.exp(1j * wi * plant.ts)) for wi in w]).ravel()
        ax[0].semilogx(f, 20 * np.log10(np.abs(h)), ls, label=lab)
        ax[1].semilogx(f, np.degrees(np.unwrap(np.angle(h))), ls, label=lab)
    ax[0].axhline(0, color="k", lw=0.6)
    ax[1].axhline(-180, color="k", lw=0.6)
    ax[0].set_ylabel("magnitude [dB]")
    ax[1].set_ylabel("phase [deg]")
    ax[1].set_xlabel("frequency [Hz]")
    ax[0].legend(fontsize=8)
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    savefig(fig, path)


def learned_compensation_figure(entries, path, title: str = "") -> None:
    """Learned compensation ``w_NN`` against NN2's input ``w = r + w_NN`` (one panel per
    entry), next to the true modified inverse of the (possibly shifted) zone relative to
    the constant bias, eq. (7): ``b - c`` for ``w > 0``, ``a - c`` for ``w < 0``.

    ``entries``: list of dicts with keys ``label, w, wnn, a, b, c``."""
    fig, axs = plt.subplots(1, len(entries), figsize=(4.2 * len(entries), 3.8), squeeze=False)
    for ax, ent in zip(axs[0], entries, strict=True):
        ax.plot(ent["w"], ent["wnn"], ".", ms=1.5, alpha=0.4, color="tab:blue",
                label="learned w_NN (last 4 s)")
        lim = max(0.2, float(np.max(np.abs(ent["w"]))) if len(ent["w"]) else 0.2)
        ww = np.linspace(-lim, lim, 401)
        true = np.where(ww > 0, ent["b"] - ent["c"], ent["a"] - ent["c"])
        ax.plot(ww, true, "k-", lw=1.5, label="true modified inverse (7)")
        ax.set_xlim(-lim, lim)
        ax.set_xlabel("NN2 input w = r + w_NN")
        ax.set_ylabel("w_NN = u - r - c")
        ax.set_title(ent["label"], fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    savefig(fig, path)


def weight_trace_figure(traces, path, title: str = "") -> None:
    """Sign diagnosis: lead output r vs NN1's tau_hat, E = r - tau_hat, and the norms of
    the output weights over time, one column per variant.

    ``traces``: list of dicts with keys ``label, t, r, tau_hat, tw, W, Wi`` (``tw`` the
    times of the weight samples)."""
    fig, axs = plt.subplots(3, len(traces), figsize=(5.5 * len(traces), 7.5), sharex="col",
                            squeeze=False)
    for j, tr in enumerate(traces):
        ax = axs[:, j]
        ax[0].plot(*envelope(tr["t"], tr["r"]), "k", lw=0.7, label="r (lead output)")
        ax[0].plot(*envelope(tr["t"], tr["tau_hat"]), "tab:red", lw=0.9,
                   label="tau_hat (NN1)")
        ax[0].set_ylabel("r, tau_hat")
        ax[0].set_title(tr["label"], fontsize=9)
        ax[0].legend(fontsize=7, loc="lower left")
        ax[1].semilogy(*envelope(tr["t"], np.abs(tr["r"] - tr["tau_hat"]) + 1e-12),
                       "tab:purple", lw=0.7)
        ax[1].set_ylabel("|E| = |r - tau_hat|")
        ax[2].semilogy(tr["tw"], tr["W"], "tab:red", label="||W|| (NN1)")
        ax[2].semilogy(tr["tw"], tr["Wi"], "tab:blue", label="||Wi|| (NN2)")
        ax[2].set_ylabel("weight norm")
        ax[2].set_xlabel("time [s]")
        ax[2].legend(fontsize=7, loc="upper left")
        for a in ax:
            a.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    savefig(fig, path)
