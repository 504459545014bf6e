"""Lead controller of the classical loop (paper Section II.C, Fig. 3).

``C(s) = K (1 + s/wz) / (1 + s/wp)``, discretised by Tustin at the plant's sample time.
:func:`design_lead` places the crossover and phase margin on the plant linearised at
``x = 0``; :func:`margins` reports them with python-control.  The compiled step
:func:`lead_step` is scipy.signal.lfilter's DF-II transposed form with a one-element state,
so a loop can run in chunks and resume exactly.

scipy and python-control are imported only where they are used: the design, the
stability check of a scenario and :func:`design_integral` go through the numpy replicas
of :mod:`nnbc._lti` (the same numbers, bit for bit), so that building a scenario and
running it loads neither scipy.signal nor python-control (with matplotlib, about 140 MB
of modules); only scipy.optimize (brentq) and scipy.interpolate (python-control's spline
fallback, replicated with scipy's own splines).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from nnbc.errors import InputError
from nnbc.model import _lti


@dataclass(frozen=True)
class Lead:
    """Continuous lead ``K (1 + s/wz) / (1 + s/wp)``, discretised by Tustin.

    Parameters
    ----------
    K : float
        Gain at low frequency.
    wz, wp : float
        Zero and pole [rad/s] (``wz < wp``: a lead; ``wz > wp``: a lag).
    """

    K: float
    wz: float
    wp: float

    def __post_init__(self):
        for key in ("K", "wz", "wp"):
            v = getattr(self, key)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"must be positive and finite, got {v}", key=f"controller.{key}")

    @property
    def fz(self) -> float:
        """The zero's frequency [Hz]."""
        return self.wz / (2 * np.pi)

    @property
    def fp(self) -> float:
        """The pole's frequency [Hz]."""
        return self.wp / (2 * np.pi)

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` of C(s) = K (1 + s/wz)/(1 + s/wp), highest power first."""
        return np.array([self.K / self.wz, self.K]), np.array([1.0 / self.wp, 1.0])

    def discrete(self, ts: float) -> tuple[np.ndarray, np.ndarray]:
        """Tustin coefficients ``(b0, b1), (1, a1)`` in ``z^-1``."""
        b, a = self.continuous()
        bd, ad = _bilinear(b, a, ts)
        return bd / ad[0], ad / ad[0]

    def tf(self, ts: float):
        """The discretised lead as a python-control transfer function."""
        import control

        bd, ad = self.discrete(ts)
        return control.tf(bd, ad, ts)


def _bilinear(b, a, ts):
    """scipy.signal.bilinear(b, a, fs=1/ts), through the numpy replica when it applies."""
    out = _lti.tustin1(b, a, ts)
    if out is None:
        from scipy import signal

        out = signal.bilinear(b, a, fs=1.0 / ts)
    return out




def _freq(sys_num, sys_den, w, ts):
    zinv = np.exp(-1j * w * ts)
    return np.polyval(sys_num[::-1], zinv) / np.polyval(sys_den[::-1], zinv)


def design_lead(plant, fc: float = 5.0, pm: float = 60.0, x0: float = 0.0) -> Lead:
    """Lead controller giving crossover ``fc`` [Hz] and phase margin ``pm`` [deg] on
    the plant linearised at ``x0`` (output-polynomial slope times G(z)).

    Parameters
    ----------
    plant : HWModel
        The (identified) plant model.
    fc : float
        Crossover frequency [Hz], below the Nyquist frequency.
    pm : float
        Phase margin [deg], in (0, 90).
    x0 : float
        Linear-block output at which the output polynomial is linearised.

    Returns
    -------
    Lead
        The designed controller (check it with :func:`margins`).

    The phase lead needed at ``fc`` is ``phi = pm - 180 - arg P``; the zero and pole
    sit at ``fc / sqrt(alpha)`` and ``fc * sqrt(alpha)`` so that the maximum lead is at
    ``fc``; ``alpha`` is solved so that the *discretised* lead gives exactly ``phi`` at
    ``fc``, and ``K`` so that ``|C P| = 1`` there.  When the plant already has more phase
    than asked for (``phi < 0``), ``alpha < 1`` and the same form is a lag.
    """
    if not (np.isfinite(fc) and fc > 0):
        raise InputError(f"crossover must be positive, got {fc}", key="controller.fc")
    if not (np.isfinite(pm) and 0 < pm < 90):
        raise InputError(f"phase margin must be in (0, 90) deg, got {pm}", key="controller.pm")
    ts = plant.ts
    if fc >= 0.5 / ts:
        raise InputError(f"{fc:g} Hz is {'at' if fc == 0.5 / ts else 'above'} "
                         f"the Nyquist frequency 1/(2 Ts) = {0.5 / ts:g} Hz; a crossover "
                         "must lie below it", key="controller.fc")
    wc = 2 * np.pi * fc
    num = np.asarray(plant.pack().num) * plant.output_slope(x0)
    den = np.asarray(plant.pack().den)
    p = _freq(num, den, wc, ts)
    phi = np.radians(pm) - np.pi - np.angle(p)
    phi = (phi + np.pi) % (2 * np.pi) - np.pi
    if phi >= np.radians(75):
        raise InputError(f"{pm} deg at {fc} Hz needs {np.degrees(phi):.0f} deg "
                         "of lead; a single lead gives at most 75", key="controller.pm")

    def lead_of(alpha):
        s = np.sqrt(alpha)
        return Lead(1.0, wc / s, wc * s)

    def phase_err(alpha):
        bd, ad = lead_of(alpha).discrete(ts)
        return np.angle(_freq(bd, ad, wc, ts)) - phi

    if phi <= np.radians(-75):
        raise InputError(f"{pm} deg at {fc} Hz needs {np.degrees(phi):.0f} deg "
                         "of lag; a single lag gives at most 75", key="controller.pm")
    # alpha > 1: lead; alpha < 1 (more phase than asked for): the same form acts as a lag.
    from scipy import optimize

    alpha = optimize.brentq(phase_err, 1e-4, 1e4, xtol=1e-14)
    base = lead_of(alpha)
    bd, ad = base.discrete(ts)
    K = 1.0 / abs(_freq(bd, ad, wc, ts) * p)
    return Lead(float(K), float(base.wz), float(base.wp))


def margins(plant, lead: Lead, x0: float = 0.0, extra=None) -> dict:
    """Gain and phase margins of the loop ``C P`` (python-control's stability_margins).

    Parameters
    ----------
    plant : HWModel
        The plant, linearised at ``x0``.
    lead : Lead
        The controller.
    x0 : float
        Linearisation point (linear-block output).
    extra : control.TransferFunction, optional
        A python-control system in series (e.g. an integral term).

    Returns
    -------
    dict
        Gain margin (ratio and dB), phase margin [deg], crossover and phase-crossover
        frequencies [Hz], and whether the closed loop is stable (all poles inside the
        unit circle).
    """
    import warnings

    import control

    L = lead.tf(plant.ts) * plant.linearize(x0)
    if extra is not None:
        L = L * extra
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _, wpc, wgc, _ = control.stability_margins(L, returnall=False)
    cl = control.feedback(L, 1)
    poles = control.poles(cl)
    return {
        "gain_margin": float(gm),
        "gain_margin_db": float(20 * np.log10(gm)) if np.isfinite(gm) and gm > 0 else float(gm),
        "phase_margin_deg": float(pm),
        "crossover_hz": float(wgc / (2 * np.pi)),
        "phase_crossover_hz": float(wpc / (2 * np.pi)),
        "closed_loop_stable": bool(np.all(np.abs(poles) < 1.0)),
        "max_pole_radius": float(np.max(np.abs(poles))),
    }


def _integral_z(wi: float, ts: float):
    bd, ad = _bilinear([1.0, wi], [1.0, 0.0], ts)
    return bd / ad[0], ad / ad[0]


def integral_tf(wi: float, ts: float):
    """``(1 + wi/s)`` discretised by Tustin, as python-control system (for margins)."""
    import control

    return control.tf(*_integral_z(wi, ts), ts)


def loop_check(plant, lead: Lead, x0: float = 0.0, wi: float | None = None) -> dict:
    """The part of :func:`margins` (with ``extra = integral_tf(wi, ts)`` if ``wi`` is
    given) that the scenario check and :func:`design_integral` use: phase margin,
    crossover, closed-loop stability and largest pole radius, the same numbers bit for
    bit; computed with numpy (:func:`nnbc._lti.loop_margins`) unless python-control
    would take another path, then with :func:`margins`."""
    ts = plant.ts
    num, den = plant.tf_z()
    factors = [lead.discrete(ts), (plant.output_slope(x0) * num, den)]
    if wi is not None:
        factors.append(_integral_z(wi, ts))
    r = _lti.loop_margins(factors, ts)
    if r is None:
        m = margins(plant, lead, x0, extra=None if wi is None else integral_tf(wi, ts))
        return {k: m[k] for k in ("phase_margin_deg", "crossover_hz", "closed_loop_stable",
                                  "max_pole_radius")}
    poles = r["poles"]
    return {
        "phase_margin_deg": float(r["phase_margin_deg"]),
        "crossover_hz": float(r["wgc"] / (2 * np.pi)),
        "closed_loop_stable": bool(np.all(np.abs(poles) < 1.0)),
        "max_pole_radius": float(np.max(np.abs(poles))),
    }


@functools.lru_cache(maxsize=64)
def design_integral(plant, lead: Lead, min_pm: float = 45.0, x0: float = 0.0) -> float:
    """Largest integral corner ``wi`` [rad/s] of ``C(s) (1 + wi/s)`` that keeps the phase
    margin at or above ``min_pm`` deg (root of python-control's phase margin minus
    ``min_pm``, relative tolerance 1e-6; cached per plant and lead).  Computed with
    :func:`loop_check` (python-control's numbers bit for bit) and scipy's brentq."""
    base = loop_check(plant, lead, x0)
    if base["phase_margin_deg"] < min_pm:
        raise InputError(f"the lead alone has {base['phase_margin_deg']:.1f} deg "
                         f"phase margin, below the {min_pm} deg asked of the integral design",
                         key="controller")

    def pm_of(wi):
        m = loop_check(plant, lead, x0, wi=wi)
        return m["phase_margin_deg"] if m["closed_loop_stable"] else -1.0

    wc = 2 * np.pi * base["crossover_hz"]
    lo, hi = 1e-3 * wc, wc
    if pm_of(hi) >= min_pm:
        return float(hi)
    # Solve in log(wi); step back to the safe side of the root.
    from scipy import optimize

    x = optimize.brentq(lambda lw: pm_of(np.exp(lw)) - min_pm, np.log(lo), np.log(hi),
                        xtol=1e-6)
    wi = float(np.exp(x))
    while pm_of(wi) < min_pm:
        wi *= 1 - 1e-6
    return wi
