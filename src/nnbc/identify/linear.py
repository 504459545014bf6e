"""Starting values for the linear block: equation-error (ARX) estimates, a grid of real
poles, and the output-error optimal numerator, offset and initial states for a given
denominator (the simulated output ``B/F w + c + free response`` is linear in them)."""

from __future__ import annotations

from itertools import combinations_with_replacement

import numpy as np
from scipy.signal import butter, lfilter, sosfiltfilt

#: Real pole values tried for the denominator search.
POLE_GRID = (-0.99, -0.9, -0.5, 0.0, 0.5, 0.9, 0.99, 0.999, 0.9995)


def stabilise(f: np.ndarray, rmax: float = 1.0) -> np.ndarray:
    """Reflect poles outside radius ``rmax`` into the unit disc."""
    if f.size <= 1:
        return f
    r = np.roots(f)
    big = np.abs(r) > rmax
    if not np.any(big):
        return f
    r[big] = 1.0 / np.conj(r[big])
    return np.real(np.poly(r))


def free_basis(F: np.ndarray, nz: int, n: int) -> np.ndarray:
    """``(n, nz)`` zero-input responses of the DF-II transposed filter with denominator
    ``F`` from the unit states ``e_j`` (they do not depend on the numerator)."""
    if nz == 0:
        return np.zeros((n, 0))
    a = np.concatenate([F, np.zeros(max(0, nz + 1 - len(F)))])
    b = np.zeros(a.size)
    out = np.empty((n, nz))
    zeros = np.zeros(n)
    for j in range(nz):
        zi = np.zeros(a.size - 1)
        zi[j] = 1.0
        out[:, j] = lfilter(b, a, zeros, zi=zi)[0]
    return out


def arx(ws, ys, nb, nf, nk, integrator):
    """Equation-error (ARX) estimate of B, F from several experiments (F without the
    integrator factor if ``integrator``); a starting point only."""
    nfp = nf - 1 if integrator else nf
    As, rhs = [], []
    for w, y in zip(ws, ys, strict=True):
        if integrator:
            y = np.diff(y, prepend=y[0])
        n = y.size
        k0 = max(nfp, nk + nb - 1)
        if n - k0 < 2:
            continue
        cols = [-y[k0 - i: n - i] for i in range(1, nfp + 1)]
        cols += [w[k0 - nk - j: n - nk - j] for j in range(nb)]
        cols.append(np.ones(n - k0))
        As.append(np.column_stack(cols))
        rhs.append(y[k0:])
    th, *_ = np.linalg.lstsq(np.vstack(As), np.concatenate(rhs), rcond=None)
    f = stabilise(np.concatenate([[1.0], th[:nfp]]), 0.999)
    return th[nfp: nfp + nb], f


_BASIS_CACHE: dict = {}


def _basis(F, nz, n):
    """:func:`free_basis`, cached (the same denominator is scored with many inputs);
    ``None`` when it blows up."""
    key = (tuple(np.round(F, 15)), nz, n)
    if key in _BASIS_CACHE:
        return _BASIS_CACHE[key]
    with np.errstate(all="ignore"):
        b = free_basis(F, nz, n)
    if not np.all(np.isfinite(b)) or np.max(np.abs(b)) > 1e150:
        b = None
    if len(_BASIS_CACHE) > 64:
        _BASIS_CACHE.clear()
    _BASIS_CACHE[key] = b
    return b


def separable(ws, ys, F, nb, nk, nz, ramp: bool = False):
    """Output-error optimal numerator, offset and initial states for denominator ``F``
    (normal equations of the column-scaled regressors).  ``ramp``: one more regressor,
    the response of ``q^-nk / F`` to a constant input (an input offset ``u0`` gives
    ``-B(1) u0`` times it after the first ``nb`` samples; with an integrator in ``F`` it
    is the ramp a constant input offset makes).

    Returns ``(b, c, zis, cost, d)`` (``d`` the ramp coefficient, 0 without ``ramp``) or
    ``None`` when ``1/F`` blows up on the data."""
    n_exp = len(ws)
    nr = int(bool(ramp))
    p = nb + 1 + nr + n_exp * nz
    G = np.zeros((p, p))
    h = np.zeros(p)
    yy = 0.0
    for e, (w, y) in enumerate(zip(ws, ys, strict=True)):
        with np.errstate(all="ignore"):
            wf = lfilter([1.0], F, w)
        if not np.all(np.isfinite(wf)) or np.max(np.abs(wf)) > 1e150:
            return None
        n = w.size
        cols = np.zeros((n, nb + 1 + nr + nz), order="F")  # column writes are contiguous
        for j in range(nb):
            d = nk + j
            cols[d:, j] = wf[: n - d]
        cols[:, nb] = 1.0
        if nr:
            with np.errstate(all="ignore"):
                rf = lfilter([1.0], F, np.ones(n))
            if not np.all(np.isfinite(rf)) or np.max(np.abs(rf)) > 1e150:
                return None
            cols[nk:, nb + 1] = rf[: n - nk]
        if nz:
            fb = _basis(F, nz, n)
            if fb is None:
                return None
            cols[:, nb + 1 + nr:] = fb
        k0 = nb + 1 + nr
        idx = list(range(k0)) + list(range(k0 + e * nz, k0 + (e + 1) * nz))
        G[np.ix_(idx, idx)] += cols.T @ cols
        h[idx] += cols.T @ y
        yy += float(y @ y)
    d = np.sqrt(np.diag(G))
    d[d == 0] = 1.0
    Gs = G / d[:, None] / d[None, :]
    try:
        th = np.linalg.lstsq(Gs, h / d, rcond=1e-12)[0] / d
    except np.linalg.LinAlgError:
        return None
    cost = max(yy - 2 * float(th @ h) + float(th @ G @ th), 0.0)
    k0 = nb + 1 + nr
    zis = [th[k0 + e * nz: k0 + (e + 1) * nz] for e in range(n_exp)]
    return th[:nb], float(th[nb]), zis, cost, float(th[nb + 1]) if nr else 0.0


def prefiltered_arx(ws, ys, nb, nf, nk, integrator):
    """ARX on the raw data and on low-pass prefiltered data (2nd-order Butterworth,
    cut-offs from Nyquist down to 1/300 of it), each scored by its simulation error with
    the best offset; the best denominator (prefiltering matters for fast-sampled noisy
    data, where raw ARX is swamped by the noise)."""
    best = None
    n_min = min(y.size for y in ys)
    for frac in (None, 0.3, 0.1, 0.03, 0.01, 0.003):
        if frac is None:
            wf, yf = ws, ys
        else:
            if 10 * frac * n_min < 1 or n_min < 20:
                continue
            sos = butter(2, frac, output="sos")
            wf = [sosfiltfilt(sos, w) for w in ws]
            yf = [sosfiltfilt(sos, y) for y in ys]
        try:
            b, f = arx(wf, yf, nb, nf, nk, integrator)
        except (np.linalg.LinAlgError, ValueError):
            continue
        F = np.convolve([1.0, -1.0], f) if integrator else f
        cost = 0.0
        with np.errstate(all="ignore"):
            for w, y in zip(ws, ys, strict=True):
                e = y - lfilter(np.concatenate([np.zeros(nk), b]), F, w)
                cost += float(np.sum((e - e.mean()) ** 2))
        if np.isfinite(cost) and (best is None or cost < best[0]):
            best = (cost, b, f)
    if best is None:
        return np.zeros(nb), np.concatenate([[1.0], np.zeros(nf - (1 if integrator else 0))])
    return best[1], best[2]


def denominator_candidates(ws, ys, nb, nf, nk, nz, integrator, max_combos=250, seed=0,
                           ramp: bool = False):
    """Denominators to start the output-error fit from: combinations of real poles from
    a grid spanning fast to integrating dynamics, plus the (prefiltered) ARX estimate,
    each scored with its optimal numerator, offset and initial states (:func:`separable`).
    Returns ``[(cost, F_reduced)]`` sorted by cost (``F_reduced`` without the integrator
    factor)."""
    nfree = nf - (1 if integrator else 0)
    grid = [p for p in POLE_GRID if not (integrator and p == 1.0)]
    combos = list(combinations_with_replacement(grid, nfree)) if nfree > 0 else [()]
    if len(combos) > max_combos:
        rng = np.random.default_rng(seed)
        idx = rng.choice(len(combos), max_combos, replace=False)
        combos = [combos[i] for i in idx]
    cands = [np.real(np.poly(c)) if c else np.ones(1) for c in combos]
    cands.append(prefiltered_arx(ws, ys, nb, nf, nk, integrator)[1])
    out = []
    for fr in cands:
        F = np.convolve([1.0, -1.0], fr) if integrator else fr
        r = separable(ws, ys, F, nb, nk, nz, ramp)
        if r is not None and np.isfinite(r[3]):
            out.append((r[3], fr))
    out.sort(key=lambda t: t[0])
    return out
