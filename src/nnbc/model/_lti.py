"""numpy-only replicas of the few scipy / python-control computations on the run path.

Building a scenario designs the lead (a Tustin discretisation and a root of the phase
error) and checks the linearised loop's stability; the integral corner of
``lead-integral`` and the learning rate of ``nn-tracking`` are the root of a phase-margin
curve.  With scipy.signal, scipy.optimize and python-control these computations pull in
about 140 MB of modules (python-control also imports matplotlib) for a few dozen
floating-point operations.  The functions here repeat the *same* operations, in the same
order, with the same numpy primitives, so that their results are bit for bit those of

* :func:`tustin1`: ``scipy.signal.bilinear`` for a first-order ``b, a``,
* :func:`loop_margins`: the phase margin and gain crossover of
  ``control.stability_margins`` (the polynomial method for discrete-time systems, and its
  fallback to frequency-response data interpolated by ``scipy.interpolate.splprep``,
  which python-control takes for the paper plant; that spline is scipy's own, so
  scipy.interpolate is still imported there) and the closed-loop poles of
  ``control.poles(control.feedback(L, 1))``, for ``L = C(z) P(z) [I(z)]``.

``tests/model/test_lti.py`` compares each against the library function it replaces on the
default scenario and on random parameter sets.  Where python-control would take another
path (its "numerical inaccuracy" fallback to frequency-response data, an improper loop, a
zero numerator, no poles, non-finite coefficients), :func:`loop_margins` returns
``None`` and the caller uses python-control itself.
"""

from __future__ import annotations

import math

import numpy as np

_EPS = np.finfo(float).eps


def tustin1(b, a, ts: float):
    """``scipy.signal.bilinear(b, a, fs=1/ts)`` for ``len(b), len(a) <= 2`` (the leading
    coefficient first), normalised by the leading denominator coefficient; ``None``
    where scipy would take another path (leading zeros, a near-zero leading numerator)."""
    b = np.atleast_1d(np.asarray(b, dtype=float))
    a = np.atleast_1d(np.asarray(a, dtype=float))
    if b.ndim != 1 or a.ndim != 1 or len(b) != 2 or len(a) != 2 or b[0] == 0 or a[0] == 0:
        return None
    fs = 1.0 / ts
    fac = np.sqrt(fs * 2)
    r = np.float64(1) / fac  # (z + 1) / fac, numpy.polynomial order (low first)
    # sum_q b_q zp1^(N-q) zm1^q with N = 1: low-order coefficient first
    n_lo = b[1] * r + b[0] * (-fac)
    n_hi = b[1] * r + b[0] * fac
    d_lo = a[1] * r + a[0] * (-fac)
    d_hi = a[1] * r + a[0] * fac
    num = np.array([n_hi, n_lo])
    den = np.array([d_hi, d_lo])
    if den[0] == 0 or not np.all(np.isfinite(num)) or not np.all(np.isfinite(den)):
        return None
    num, den = num / den[0], den / den[0]  # scipy.signal.normalize
    if abs(num[0]) <= 1e-14:
        return None
    return num, den


def _tf(num, den):
    """python-control's TransferFunction(num, den) for SISO float coefficients: copies,
    a zero numerator gets the denominator 1, leading zeros are cut."""
    num = np.array(num)
    den = np.array(den)
    if not np.any(den):
        raise ValueError("zero denominator")
    if not np.any(num):
        den = np.ones(1)
    return _trim(num), _trim(den)


def _trim(p):
    for k in range(p.size):
        if p[k]:
            return p[k:]
    return np.zeros(1)


def _mul(n1, d1, n2, d2):
    """TransferFunction.__mul__ for SISO systems (python-control's _add_siso onto 0/1)."""
    ns = np.polymul(n1, n2)
    ds = np.polymul(d1, d2)
    num = np.polyadd(np.polymul(np.array([0]), ds), np.polymul(ns, np.array([1])))
    den = np.polymul(np.array([1]), ds)
    return _tf(num, den)


def _poles(num, den):
    """TransferFunction.poles() for a SISO system (_common_den with tf2zpk: the roots of
    the normalised denominator, real where the imaginary part is below tolerance, then
    the roots of their polynomial); ``None`` on python-control's other paths."""
    if abs(num).max() <= _EPS or abs(num[0] / den[0]) <= 1e-14 or len(den) < 2:
        return None
    p = np.roots(den / den[0])
    imag_tol = 2 * math.sqrt(_EPS)
    found = []
    for c in p:
        if abs(c.imag) < imag_tol:
            c = c.real
        found.append(c)
    d = np.zeros(len(found) + 1)
    d[:] = np.poly(found).real
    poles = np.array(list(np.roots(d))).astype(complex)
    return poles if poles.size else None


def _frequency_range(num, den, ts):
    """control.freqplot._default_frequency_range for a discrete SISO system (1000
    points, one decade around the features), cut below the Nyquist frequency."""
    poles = _poles(num, den)
    if poles is None:
        return None
    fn = math.pi / ts
    feats = np.concatenate((np.abs(poles), np.abs(np.roots(num).astype(complex))))
    drop = np.isclose(feats.imag, 0.0) & ((feats.real <= 0.) | (np.abs(feats.real - 1.0) < 1.e-10))
    if np.any(drop):
        feats = feats[~drop]
    with np.errstate(all="ignore"):
        feats = np.abs(np.log(feats) / (1.j * ts))
    feats = np.concatenate([np.array(()), feats])
    if feats.shape[0] == 0:
        feats = np.array([1.])
    with np.errstate(all="ignore"):
        feats = np.log10(feats)
    if not np.all(np.isfinite(feats)):
        return None
    lo = np.rint(np.min(feats) - 1)
    hi = np.rint(np.max(feats) + 1)
    lo = min(lo, np.log10(min([fn * 0.9])))
    hi = max(hi, np.log10(max([fn * 0.9])))
    omega = np.logspace(lo, hi, num=1000, endpoint=True)
    return omega[omega < np.pi / ts]


def _pm_frd(num, den, ts):
    """Phase margin and gain crossover of stability_margins' FRD fallback: the response
    on the default frequency grid, interpolated by splprep (s = 0, weights
    1 / (|L| + 0.001)), crossings of |L| = 1 between grid points solved by brentq."""
    from scipy import optimize
    from scipy.interpolate import splev, splprep

    omega = _frequency_range(num, den, ts)
    if omega is None or omega.size < 2:
        return None
    omega = np.sort(np.asarray(omega, dtype=float))
    z = np.atleast_1d(np.exp(1j * omega * ts)).astype(complex, copy=False)
    with np.errstate(all="ignore"):
        fr = np.polyval(num, z) / np.polyval(den, z)
    if not np.all(np.isfinite(fr)):
        return None
    degree = 3 if omega.size > 3 else omega.size - 1
    tck, _ = splprep(u=omega, x=[np.real(fr), np.imag(fr)], w=1.0 / (np.absolute(fr) + 0.001),
                     s=0.0, k=degree)

    def resp(ws):
        out = np.empty(len(ws), dtype=complex)
        for k, w in enumerate(ws):
            fr = splev(w, tck, der=0)
            out[k] = fr[0] + 1.0j * fr[1]
        return out

    def mod(w):
        return np.abs(resp(np.array(w, ndmin=1))[0]) - 1

    widx = np.where(np.diff(np.sign(np.abs(resp(omega)) - 1)))[0]
    wc = np.array([optimize.brentq(mod, omega[i], omega[i + 1]) for i in widx])
    pm_all = np.remainder(np.angle(resp(np.array(wc, ndmin=1)), deg=True), 360.) - 180.
    return pm_all, wc


def loop_margins(factors, ts: float):
    """Phase margin [deg], gain crossover [rad/s] and the closed-loop poles of the
    discrete loop ``L = factors[0] * factors[1] * ...`` (each ``(num, den)`` in positive
    powers of ``z``, as given to ``control.tf(num, den, ts)``), as python-control 0.10's
    ``stability_margins(L)`` (phase-margin part, polynomial method or its fallback to
    interpolated frequency-response data) and ``poles(feedback(L, 1))`` compute them.
    ``None`` where python-control would take a path not repeated here."""
    if not all(np.all(np.isfinite(np.asarray(p, dtype=float))) for f in factors for p in f):
        return None
    tfs = []
    for num, den in factors:
        num = np.asarray(num)
        den = np.asarray(den)
        if num.ndim != 1 or den.ndim != 1 or num.dtype != np.float64 or den.dtype != np.float64:
            return None
        if not np.any(num) or not np.any(den):
            return None
        tfs.append(_tf(num, den))
    num, den = tfs[0]
    for n2, d2 in tfs[1:]:
        num, den = _mul(num, den, n2, d2)
    if not np.any(num) or not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        return None
    p_q = len(num) - len(den)
    if p_q > 0:
        return None  # improper: python-control raises
    num_inv, den_inv = num[::-1], den[::-1]
    p1 = np.polymul(num, num_inv)
    p2 = np.polymul(den, den_inv)
    if p_q < 0:
        p1 = np.polymul(p1, [1] + [0] * (-p_q))
    if np.linalg.norm(p1) < 1e-4 * np.linalg.norm(p2):
        # method "best": python-control falls back to frequency-response data
        r = _pm_frd(num, den, ts)
        if r is None:
            return None
        pm_all, w = r
    else:
        # gain crossover: |L(z)| = 1 on the unit circle (_poly_z_mag1_crossing, epsw = 0)
        z = np.roots(np.polysub(p1, p2))
        eps = _EPS ** (1 / len(p2))
        z = z[np.abs(np.abs(z) - 1.) < eps]
        zarg = np.angle(z)
        zidx = (0 <= zarg) * (zarg < np.pi)
        w = zarg[zidx] / ts
        z = z[zidx]
        z = z[w > 0.0]
        w = w[w > 0.0]
        x = np.atleast_1d(z).astype(complex, copy=False)
        with np.errstate(all="ignore"):
            resp = np.polyval(num, x) / np.polyval(den, x)
        idx = np.argsort(w)
        w = w[idx]
        resp = resp[idx]
        pm_all = np.remainder(np.angle(resp, deg=True), 360.) - 180.
    if pm_all.shape[0]:
        pmidx = np.where(np.abs(pm_all) == np.amin(np.abs(pm_all)))[0]
        pm, wgc = pm_all[pmidx][0], w[pmidx][0]
    else:
        pm, wgc = float("inf"), float("nan")
    # closed loop: feedback(L, 1), then poles()
    cnum = np.polymul(num, np.array([1.]))
    cden = np.polyadd(np.polymul(np.array([1.]), den), 1 * np.polymul(np.array([1.]), num))
    cnum, cden = _tf(cnum, cden)
    if not np.any(cnum):
        return None
    poles = _poles(cnum, cden)
    if poles is None:
        return None
    return {"phase_margin_deg": pm, "wgc": wgc, "poles": poles}
