"""Baseline compensators: the oracle inverse (reads the true zone; a reference, not an
upper bound: docs/heldout.md) and an adaptive dead-zone inverse.  (``constant-bias`` and
``lead-integral`` are in :mod:`nnbc.compensators`.)

Both use the smooth switch of Zhou, Wen & Zhang (2006):
``phi_r = (1 + tanh(r / delta)) / 2``, ``phi_l = 1 - phi_r``, and the dead-zone inverse
for unit slopes, ``u = phi_r (r + b) + phi_l (r + a) = r + (a + b)/2 + (b - a)/2 tanh(r/delta)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from nnbc.compensators.base import Compensator, rest_error_scale
from nnbc.errors import InputError
from nnbc.kernels.codes import Kind
from nnbc.kernels.records import AS, AdaptiveParams, AdaptiveState, OracleParams


@dataclass(frozen=True)
class OracleInverse(Compensator):
    """Smoothed exact inverse of the *true* dead zone of each sample (not realisable: it
    reads the true edges).  Not an upper bound: it keeps the lead's velocity error and its
    smooth switch leaves a residual zone near ``r = 0`` (docs/heldout.md).
    ``delta``: width of the smooth switch (composes with the dead zone to the identity for
    ``|r| >> delta``)."""

    name: ClassVar[str] = "oracle-inverse"
    kind: ClassVar[int] = Kind.ORACLE
    not_exportable: ClassVar[str] = (
        "it reads the true dead-zone edges of every sample (an upper bound in simulation, "
        "not realisable on an actuator)")
    diag_names: ClassVar[tuple] = ("valve_flow",)
    delta: float = 1e-3

    def __post_init__(self):
        if not (math.isfinite(self.delta) and self.delta > 0):
            raise InputError(f"must be positive, got {self.delta}", key="compensator.delta")

    def pack(self, ctx, rng):
        return np.array(OracleParams(delta=self.delta)), np.zeros(1)




@dataclass(frozen=True)
class AdaptiveInverse(Compensator):
    """Adaptive dead-zone inverse (Tao & Kokotovic 1994, unit slopes, in the smooth form
    of Zhou, Wen & Zhang 2006): ``u = r + phi_r b_hat + phi_l a_hat``; both edges are
    adapted online from the normalised tracking error ``en = e / (1 + (e/e0)^2)``,
    ``db_hat/dt = gamma phi_r en g``, ``da_hat/dt = gamma phi_l en g`` with the gate
    ``g = 1 / (1 + (r / h)^2)``, ``h`` the identified half width (the edges matter, and are
    adapted, only near rest) (forward Euler; the
    normalisation, in the spirit of Tao & Kokotovic's normalised gradient, keeps large
    transient errors from winding the edges up; ``e0`` defaults to the constant-bias
    loop's worst steady-state error, ``(b - a)/2 / K``), with projection onto
    ``[a0 - span, b0 + span]`` and ``a_hat <= b_hat``.  The edges start at the identified
    ones.  Known limitation (docs/compensator.md): the edge *difference* is not
    identifiable from the tracking error in this loop and drifts towards the projection
    bounds; the centre estimate does move to the shifted zone centre.
    ``gamma`` defaults to the integral gain of ``lead-integral`` on ``e``
    (``K wi``, 45 deg phase margin), so the two integral-type baselines adapt equally fast.
    """

    name: ClassVar[str] = "adaptive-inverse"
    kind: ClassVar[int] = Kind.ADAPTIVE
    diag_names: ClassVar[tuple] = ("b_hat",)
    gamma: float | None = None
    e0: float | None = None
    delta: float = 0.02
    span: float = 0.3
    min_pm: float = 45.0

    def __post_init__(self):
        for key in ("delta", "span"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"must be positive, got {v}", key=f"compensator.{key}")
        if self.e0 is not None and not (math.isfinite(self.e0) and self.e0 > 0):
            raise InputError(f"must be positive, got {self.e0}", key="compensator.e0")
        if self.gamma is not None and not (math.isfinite(self.gamma) and self.gamma > 0):
            raise InputError(f"must be positive, got {self.gamma}", key="compensator.gamma")

    def resolved_gamma(self, ctx) -> float:
        """The adaptation gain [1/s]: the option, or the lead's gain times the integral gain
        designed for ``min_pm``."""
        if self.gamma is not None:
            return float(self.gamma)
        from nnbc.model.lead import design_integral

        return float(ctx.lead.K * design_integral(ctx.plant, ctx.lead, self.min_pm))

    def pack(self, ctx, rng):
        a0, b0 = ctx.plant.edges
        e0 = float(self.e0) if self.e0 is not None else rest_error_scale(ctx)
        p = np.array(AdaptiveParams(gamma_ts=self.resolved_gamma(ctx) * ctx.ts,
                                    delta=self.delta, lo=a0 - self.span, hi=b0 + self.span,
                                    e0=e0, r0=0.5 * (b0 - a0)))
        return p, np.array(AdaptiveState(a_hat=a0, b_hat=b0))

    def estimates(self, cp, cs) -> dict:
        """The adapted edges ``a_hat, b_hat`` and their midpoint."""
        a, b = float(cs[AS.a_hat]), float(cs[AS.b_hat])
        return {"null_bias_estimate": 0.5 * (a + b), "edge_lower_estimate": a,
                "edge_upper_estimate": b}


