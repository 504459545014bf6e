"""``nn-null``: integral action plus a learned inverse of the valve's null region
(docs/null.md).

Per sample (equations N1-N10 of :mod:`nnbc.kernels.null`):

* N1: ``I`` integrates ``wi r`` (Tustin) except while ``|e| > e_int`` or against a command
  limit (conditional anti-windup), clamped to ``|I| <= i_limit``; ``q = r + I``;
* N2, N3: the side ``sigma`` (+1 / -1) of the low-passed demand ``q_f`` with hysteresis
  ``h``;
* N4, N5: on side ``sigma`` the inverse ``phi = sum_j theta_sigma,j Lambda_j(max(sigma q, 0))``,
  ``Lambda_j`` hat functions ``dx`` apart (``units`` per side; ``inverse = "two-edge"``:
  one unit, ``phi = theta_sigma,0``);
* N6: ``u = c + q + sigma phi``;
* N7: after ``dwell`` s on one side, ``d = gamma Ts I`` moves from ``I`` into the active
  units (``theta_j += sigma d Lambda_j``): the command does not move;
* N8: chatter (a flip near rest within ``dwell`` of the previous one) moves the left
  side's zero-flow offset inwards by ``shrink``;
* N9: projection of every weight onto ``[-span, half + span]`` and of the zero-flow width
  onto ``theta_R0 + theta_L0 >= wmin``;
* N10: the identification monitor (a rest on one side with the integral handed over, for
  ``id_time`` s): the edge estimates and their flags.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from nnbc.compensators.base import Compensator
from nnbc.compensators.zone import _alpha
from nnbc.errors import InputError
from nnbc.kernels.codes import Kind
from nnbc.kernels.records import (
    NULL_UNITS_MAX,
    NUP,
    NUS,
    NUS_SIZE,
    NUS_THETA_L,
    NUS_THETA_R,
    NullParams,
    NullState,
)

INVERSES = ("network", "two-edge")

#: "No limit" in the parameter array: the largest finite float (FLT_MAX, exact in
#: double), not inf: an exported constant must be finite in the C's ``float`` as well as
#: in ``double``, and every value of a loop that has not faulted (the C export's input
#: range check stops far below) compares with it as with inf.
NO_LIMIT = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class NNNull(Compensator):
    """Integral action plus a learned null-region inverse (docs/null.md).

    Options (``None``: derived from the identified model and the lead):
    ``inverse`` ``"network"`` (a piecewise-linear network of ``units`` hat functions per
    side over the flow demand, ``dx`` apart, default the identified half width) or
    ``"two-edge"`` (one weight per side: the ablation); ``wi`` [rad/s] integral rate
    (default ``lead-integral``'s at ``min_pm`` deg); ``e_int`` error beyond which the
    integrator holds (conditional integration); ``i_limit`` clamp of ``|I|``; ``u_min``,
    ``u_max`` the command limits for the anti-windup (default none); ``switch_cutoff``
    [Hz] low-pass of the side input; ``h`` its hysteresis (default a tenth of the half
    width); ``dwell`` [s] (default one period of the lead's crossover); ``gamma`` [1/s]
    rate of the integral-to-inverse transfer; ``shrink`` (default ``h / 2``); ``r0`` the
    near-rest scale of the chatter law (default the half width); ``span`` projection
    margin; ``wmin`` least zero-flow width; ``id_time`` [s] how long a rest must hold to
    identify an edge (default ``dwell``), ``id_band`` the demand and lead-output band of
    that rest (default ``h``), ``id_tol`` the integral left at most (default ``h / 5``)."""

    name: ClassVar[str] = "nn-null"
    kind: ClassVar[int] = Kind.NULL
    diag_names: ClassVar[tuple] = ("integral",)
    inverse: str = "network"
    units: int = 6
    dx: float | None = None
    wi: float | None = None
    min_pm: float = 40.0
    e_int: float = 0.2
    de_int: float | None = 0.5
    de_cutoff: float = 5.0
    i_limit: float = 0.3
    u_min: float | None = None
    u_max: float | None = None
    switch_cutoff: float = 50.0
    learn_cutoff: float = 5.0
    h: float | None = None
    dwell: float | None = None
    gamma: float = 1.0
    couple: float = 0.5
    shrink: float | None = None
    r0: float | None = None
    span: float = 0.3
    wmin: float = 0.0
    id_time: float | None = None
    id_band: float | None = None
    id_tol: float | None = None

    def __post_init__(self):
        if self.inverse not in INVERSES:
            raise InputError(f"must be one of {', '.join(INVERSES)}, got {self.inverse!r}",
                             key="compensator.inverse")
        if not (isinstance(self.units, int) and 1 <= self.units <= NULL_UNITS_MAX):
            raise InputError(f"must be an integer in 1..{NULL_UNITS_MAX}, got {self.units!r}",
                             key="compensator.units")
        for key in ("dx", "wi", "de_int", "h", "dwell", "shrink", "r0", "id_time", "id_band",
                    "id_tol"):
            v = getattr(self, key)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(f"must be positive, got {v}", key=f"compensator.{key}")
        for key in ("e_int", "i_limit", "span", "gamma"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"must be positive, got {v}", key=f"compensator.{key}")
        for key in ("switch_cutoff", "learn_cutoff", "de_cutoff", "wmin"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"must be >= 0, got {v}", key=f"compensator.{key}")
        if not 0 < self.min_pm < 90:
            raise InputError(f"must be in (0, 90) deg, got {self.min_pm}",
                             key="compensator.min_pm")
        if not (math.isfinite(self.couple) and 0 <= self.couple < 1):
            raise InputError(f"must be in [0, 1), got {self.couple}", key="compensator.couple")
        for key in ("u_min", "u_max"):
            v = getattr(self, key)
            if v is not None and not math.isfinite(v):
                raise InputError(f"must be finite, got {v}", key=f"compensator.{key}")
        if (self.u_min is not None and self.u_max is not None
                and not self.u_min < self.u_max):
            raise InputError(f"must be above u_min = {self.u_min}, got {self.u_max}",
                             key="compensator.u_max")

    @property
    def nk(self) -> int:
        """Units per side: ``units``, or 1 for the two-edge inverse."""
        return 1 if self.inverse == "two-edge" else int(self.units)

    def resolved(self, ctx) -> dict:
        """Every setting with its default resolved against the identified model."""
        from nnbc.model.lead import design_integral

        a0, b0 = ctx.plant.edges
        half = 0.5 * (b0 - a0)
        wi = (float(self.wi) if self.wi is not None
              else float(design_integral(ctx.plant, ctx.lead, self.min_pm)))
        h = float(self.h) if self.h is not None else 0.1 * half
        wc = math.sqrt(ctx.lead.wz * ctx.lead.wp)
        dwell = float(self.dwell) if self.dwell is not None else 2 * math.pi / wc
        if 2 * self.wmin > 2 * (half + self.span):
            raise InputError(f"must be below the projection range, got {self.wmin}",
                             key="compensator.wmin")
        return {
            "c": 0.5 * (a0 + b0), "half": half, "wi": wi, "h": h, "dwell": dwell,
            "dx": float(self.dx) if self.dx is not None else half,
            "shrink": float(self.shrink) if self.shrink is not None else 0.5 * h,
            "r0": float(self.r0) if self.r0 is not None else half,
            "id_time": float(self.id_time) if self.id_time is not None else dwell,
            "id_band": float(self.id_band) if self.id_band is not None else h,
            "id_tol": float(self.id_tol) if self.id_tol is not None else 0.2 * h,
        }

    def pack(self, ctx, rng):
        ts = ctx.ts
        rv = self.resolved(ctx)
        p = np.array(NullParams(
            c=rv["c"], ki=0.5 * rv["wi"] * ts, e_int=self.e_int, i_max=self.i_limit,
            u_lo=-NO_LIMIT if self.u_min is None else float(self.u_min),
            u_hi=NO_LIMIT if self.u_max is None else float(self.u_max),
            alpha_f=_alpha(self.switch_cutoff, ts), alpha_l=_alpha(self.learn_cutoff, ts),
            h=rv["h"], n_dwell=float(max(1, int(round(rv["dwell"] / ts)))),
            gamma_ts=self.gamma * ts, shrink=rv["shrink"], r0=rv["r0"], th_lo=-self.span,
            th_hi=rv["half"] + self.span, wmin=self.wmin, nk=float(self.nk), dx=rv["dx"],
            r_id=rv["id_band"], i_tol=rv["id_tol"],
            n_id=float(max(1, int(round(rv["id_time"] / ts)))),
            de_int=NO_LIMIT if self.de_int is None else float(self.de_int),
            alpha_d=_alpha(self.de_cutoff, ts), inv_ts=1.0 / ts, couple=self.couple),
            dtype=np.float64)
        s = np.zeros(NUS_SIZE)
        s[:NUS_THETA_R] = NullState(
            integ=0.0, r_prev=0.0, q_f=0.0, side=0.0, k_flip=0.0, r_l=0.0, u_prev=0.0,
            cnt_r=0.0, cnt_l=0.0, est_r=0.0, est_l=0.0, id_r=0.0, id_l=0.0,
            e_prev=0.0, de_f=0.0)
        s[NUS_THETA_R:NUS_THETA_R + self.nk] = rv["half"]
        s[NUS_THETA_L:NUS_THETA_L + self.nk] = rv["half"]
        return p, s

    def weights(self, cp, cs):
        """``(theta_R, theta_L)``: the units' output weights per side."""
        nk = int(cp[NUP.nk])
        return (np.array(cs[NUS_THETA_R:NUS_THETA_R + nk]),
                np.array(cs[NUS_THETA_L:NUS_THETA_L + nk]))

    def inverse_curve(self, cp, cs, x):
        """The learned command offset ``u - c - q`` over the flow demand ``x`` (negative:
        side L), with the integral at zero, for figures."""
        th_r, th_l = self.weights(cp, cs)
        x = np.asarray(x, dtype=float)
        nk, dx = int(cp[NUP.nk]), float(cp[NUP.dx])
        centres = np.arange(nk) * dx
        right = np.interp(np.maximum(x, 0), centres, th_r) if nk > 1 else th_r[0] + 0 * x
        left = np.interp(np.maximum(-x, 0), centres, th_l) if nk > 1 else th_l[0] + 0 * x
        return np.where(x >= 0, right, -left)

    def estimates(self, cp, cs) -> dict:
        """The edges as the rest commands last seen on each side with the integral handed
        over (N10); NaN and ``identified = False`` for a side never identified.  The null
        bias is their midpoint when both are identified, else NaN."""
        id_r, id_l = bool(cs[NUS.id_r] > 0), bool(cs[NUS.id_l] > 0)
        b = float(cs[NUS.est_r]) if id_r else math.nan
        a = float(cs[NUS.est_l]) if id_l else math.nan
        return {"null_bias_estimate": 0.5 * (a + b) if (id_r and id_l) else math.nan,
                "edge_lower_estimate": a, "edge_upper_estimate": b,
                "edge_lower_identified": id_l, "edge_upper_identified": id_r,
                "integral": float(cs[NUS.integ])}
