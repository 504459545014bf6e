"""Classical compensators: constant bias (the paper's Fig. 3) and lead + integral."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from nnbc.compensators.base import Compensator, rest_error_scale
from nnbc.errors import InputError
from nnbc.kernels.codes import Kind
from nnbc.kernels.records import LI, LIS, ConstantBiasParams, LeadIntegralParams, LeadIntegralState


def _bias_or_default(bias, ctx):
    return float(ctx.plant.null_bias if bias is None else bias)


@dataclass(frozen=True)
class ConstantBias(Compensator):
    """The paper's classical approach (Fig. 3): ``u = r + bias``.

    ``bias`` defaults to the identified zone centre (0.6946 for the paper's model)."""

    name: ClassVar[str] = "constant-bias"
    kind: ClassVar[int] = Kind.CONSTANT_BIAS
    bias: float | None = None

    def pack(self, ctx, rng):
        return np.array(ConstantBiasParams(_bias_or_default(self.bias, ctx))), np.zeros(1)


@dataclass(frozen=True)
class LeadIntegral(Compensator):
    """Lead plus integral action: ``u = r + bias + I``, ``I`` the Tustin integral of
    ``wi * r``, i.e. the controller ``C(s) (1 + wi/s)``.  ``wi`` [rad/s] defaults to the
    largest value keeping ``min_pm`` deg of phase margin (:func:`controllers.design_integral`).
    ``i_limit`` clamps ``|I|`` (anti-windup).  ``gate = true`` integrates ``g wi r`` with
    ``g = 1 / (1 + (e / e0)^2)`` instead, the error gate of ``nn-tracking`` (``e0``
    default: half the identified zone width over the lead gain, 0.0155): the integral
    then acts near rest only, where the null bias matters, and not during large steps."""

    name: ClassVar[str] = "lead-integral"
    kind: ClassVar[int] = Kind.LEAD_INTEGRAL
    diag_names: ClassVar[tuple] = ("integral",)
    bias: float | None = None
    wi: float | None = None
    min_pm: float = 45.0
    i_limit: float = 1.0
    gate: bool = False
    e0: float | None = None

    def __post_init__(self):
        if self.e0 is not None and not (np.isfinite(self.e0) and self.e0 > 0):
            raise InputError(f"must be positive, got {self.e0}", key="compensator.e0")
        if self.wi is not None and not (np.isfinite(self.wi) and self.wi > 0):
            raise InputError(f"must be positive, got {self.wi}", key="compensator.wi")
        if not (np.isfinite(self.i_limit) and self.i_limit > 0):
            raise InputError(f"must be positive, got {self.i_limit}", key="compensator.i_limit")

    def resolved_wi(self, ctx) -> float:
        """The integral corner frequency [rad/s]: the option, or the one designed for
        ``min_pm`` (:func:`nnbc.model.lead.design_integral`)."""
        from nnbc.model.lead import design_integral

        return float(self.wi) if self.wi is not None else design_integral(
            ctx.plant, ctx.lead, self.min_pm)

    def resolved_e0(self, ctx) -> float:
        """0 (no gate) or the gate's error scale."""
        if not self.gate:
            return 0.0
        if self.e0 is not None:
            return float(self.e0)
        return rest_error_scale(ctx)

    def pack(self, ctx, rng):
        p = np.array(LeadIntegralParams(bias=_bias_or_default(self.bias, ctx),
                                        wi_ts2=self.resolved_wi(ctx) * ctx.ts / 2,
                                        limit=self.i_limit, e0=self.resolved_e0(ctx)))
        return p, np.array(LeadIntegralState(integ=0.0, r_prev=0.0))

    def estimates(self, cp, cs) -> dict:
        """The command at rest it would give for ``r = 0``, bias plus integral: its estimate
        of the null bias (no edges)."""
        return {"null_bias_estimate": float(cp[LI.bias] + cs[LIS.integ])}


@dataclass(frozen=True)
class LeadIntegralGated(LeadIntegral):
    """``lead-integral`` with the error gate of ``nn-tracking`` (``gate = true``): the
    classical counterpart of the corrected NN, to tell what the network adds."""

    name: ClassVar[str] = "lead-integral-gated"
    gate: bool = True
