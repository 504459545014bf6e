"""``nn-zone``: a network that learns both edges of the dead zone online (docs/zone.md).

Per sample (equations Z1-Z6 of :mod:`nnbc.kernels.zone`):

* Z1: low-passed lead output ``r_f`` (switch input, corner ``switch_cutoff``) and ``r_l``
  (learning signal, corner ``learn_cutoff``);
* Z2: the recurrent direction neuron ``rho = tanh((r_f + h rho_prev) / delta)``;
* Z3: output units ``sigma_R = (1 + rho)/2``, ``sigma_L = (1 - rho)/2`` with weights
  ``b_hat, a_hat``: ``w = sigma_R b_hat + sigma_L a_hat``;
* Z4: ``u = r + w``;
* Z5a: at rest (no side flip for ``dwell`` s) ``db_hat/dt = gamma sigma_R g max(r_l, 0)``,
  ``da_hat/dt = gamma sigma_L g min(r_l, 0)``, ``g = 1/(1 + (r_l/r0)^2)``;
* Z5b: a flip of the direction neuron near rest within ``dwell`` s of the previous one
  (relay chatter: the side being left overcompensates) moves that side's edge inwards
  by ``shrink``;
* Z6: projection onto ``a0 - span <= a_hat``, ``b_hat <= b0 + span``,
  ``b_hat - a_hat >= wmin``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from nnbc.compensators.base import Compensator
from nnbc.errors import InputError
from nnbc.kernels.codes import Kind
from nnbc.kernels.records import ZS, ZoneParams, ZoneState


def _alpha(fc: float, ts: float) -> float:
    """Backward-Euler coefficient of a first-order low-pass at ``fc`` Hz (1: no filter)."""
    if fc <= 0:
        return 1.0
    wc = 2 * math.pi * fc * ts
    return wc / (1.0 + wc)


def init_admissible(a, b, lo, hi, wmin) -> bool:
    """Whether ``[a, b]`` may start the estimates: finite, ``a < b``, inside the projection
    set of Z6 (``lo <= a``, ``b <= hi``, ``b - a >= wmin``); the same test as the C
    export's ``nnbc_ctrl_init_estimates``."""
    return (math.isfinite(a) and math.isfinite(b) and lo <= a and b <= hi
            and b - a >= wmin and a < b)


@dataclass(frozen=True)
class NNZone(Compensator):
    """Dead-zone-learning network: a bistable recurrent tanh unit selects the side, two
    output units with disjoint support carry the edge estimates ``a_hat, b_hat``, learned
    from the rest error after each motion (docs/zone.md).

    Options (``None``: derived from the identified model and the lead, docs/zone.md):
    ``gamma`` [1/s] learning rate (default ``wi`` of ``lead-integral``, 45 deg PM);
    ``h`` hysteresis of the direction neuron [command units] (default a tenth of the
    identified half width); ``delta`` its tanh scale (default ``h / 4``);
    ``switch_cutoff``, ``learn_cutoff`` [Hz] low-pass corners of the switch input and of
    the learning signal; ``dwell`` [s] (default one period of the lead's design
    crossover, 2 pi / sqrt(wz wp)); ``shrink`` (default ``h / 2``); ``r0`` near-rest gate
    scale [command units] (default the identified half width); ``span`` projection margin
    around the identified edges; ``wmin`` smallest width allowed; ``a_init``, ``b_init``
    the edge estimates to start from (default the identified edges; e.g. the estimates
    saved at the end of an earlier run or flight: a warm start), inside the projection
    set Z6."""

    name: ClassVar[str] = "nn-zone"
    kind: ClassVar[int] = Kind.ZONE
    diag_names: ClassVar[tuple] = ("direction",)
    gamma: float | None = None
    h: float | None = None
    delta: float | None = None
    switch_cutoff: float = 50.0
    learn_cutoff: float = 5.0
    dwell: float | None = None
    shrink: float | None = None
    r0: float | None = None
    span: float = 0.3
    wmin: float = 0.0
    min_pm: float = 45.0
    a_init: float | None = None
    b_init: float | None = None

    def __post_init__(self):
        for key in ("gamma", "h", "delta", "dwell", "shrink", "r0"):
            v = getattr(self, key)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(f"must be positive, got {v}", key=f"compensator.{key}")
        for key in ("switch_cutoff", "learn_cutoff", "wmin"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"must be >= 0, got {v}", key=f"compensator.{key}")
        if not (math.isfinite(self.span) and self.span > 0):
            raise InputError(f"must be positive, got {self.span}", key="compensator.span")
        if self.h is not None and self.delta is not None and not self.h > self.delta:
            raise InputError(f"must be below h = {self.h} (the direction "
                             f"neuron is bistable only for h > delta), got {self.delta}",
                             key="compensator.delta")

    def resolved(self, ctx) -> dict:
        """Every setting with its default resolved against the identified model."""
        from nnbc.model.lead import design_integral

        a0, b0 = ctx.plant.edges
        half = 0.5 * (b0 - a0)
        gamma = (float(self.gamma) if self.gamma is not None
                 else float(design_integral(ctx.plant, ctx.lead, self.min_pm)))
        h = float(self.h) if self.h is not None else 0.1 * half
        delta = float(self.delta) if self.delta is not None else 0.25 * h
        if not h > delta:
            raise InputError(f"must be below h = {h}, got {delta}", key="compensator.delta")
        wc = math.sqrt(ctx.lead.wz * ctx.lead.wp)  # the lead's design crossover [rad/s]
        dwell = float(self.dwell) if self.dwell is not None else 2 * math.pi / wc
        shrink = float(self.shrink) if self.shrink is not None else 0.5 * h
        r0 = float(self.r0) if self.r0 is not None else half
        if self.wmin >= (b0 + self.span) - (a0 - self.span):
            raise InputError("must be below the projection range, "
                             f"got {self.wmin}", key="compensator.wmin")
        lo, hi = a0 - self.span, b0 + self.span
        a_init = a0 if self.a_init is None else float(self.a_init)
        b_init = b0 if self.b_init is None else float(self.b_init)
        given = self.a_init is not None or self.b_init is not None
        # the default start (the identified edges) may lie outside the set: Z6 moves it
        # there at the first sample, as always; a given start must be inside it
        if given and not init_admissible(a_init, b_init, lo, hi, self.wmin):
            key = "compensator.a_init" if self.a_init is not None else "compensator.b_init"
            raise InputError(f"the start [{a_init:g}, {b_init:g}] must be finite, ordered "
                             f"and inside the projection set (Z6: [{lo:g}, {hi:g}], width "
                             f">= wmin = {self.wmin:g})", key=key)
        return {"gamma": gamma, "h": h, "delta": delta, "dwell": dwell, "shrink": shrink,
                "r0": r0, "lo": lo, "hi": hi, "a_init": a_init, "b_init": b_init}

    def pack(self, ctx, rng):
        ts = ctx.ts
        rv = self.resolved(ctx)
        p = np.array(ZoneParams(
            gamma_ts=rv["gamma"] * ts, h=rv["h"], delta=rv["delta"],
            alpha_r=_alpha(self.switch_cutoff, ts), alpha_l=_alpha(self.learn_cutoff, ts),
            r0=rv["r0"], lo=rv["lo"], hi=rv["hi"], wmin=self.wmin,
            n_dwell=float(max(1, int(round(rv["dwell"] / ts)))), shrink=rv["shrink"]))
        s = np.array(ZoneState(a_hat=rv["a_init"], b_hat=rv["b_init"], rho=0.0, r_f=0.0,
                               r_l=0.0, k_flip=0.0))
        return p, s

    def estimates(self, cp, cs) -> dict:
        """Final estimates: the output weights are the edges."""
        a, b = float(cs[ZS.a_hat]), float(cs[ZS.b_hat])
        return {"null_bias_estimate": 0.5 * (a + b), "edge_lower_estimate": a,
                "edge_upper_estimate": b}

    def inverse(self, cp, cs, w):
        """The learned compensation ``u - r`` as a function of the switch input, on its
        saturated branches (``rho = sign(w)``), for figures: the learned inverse."""
        w = np.asarray(w, dtype=float)
        return np.where(w > 0, float(cs[ZS.b_hat]), float(cs[ZS.a_hat]))
