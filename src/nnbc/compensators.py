"""Null-bias compensators: what turns the lead output ``r`` into the EHSV command ``u``.

Every compensator is two things:

* a frozen dataclass (its options, validated, with defaults) whose :meth:`pack` returns
  a parameter array and an initial state array for the compiled kernel, and
* a compiled step ``step(p, s, r, e, a, b, diag) -> (u, fault)`` over those arrays:
  state in, state out (``s`` is updated in place), so a loop can be cut into chunks and
  resumed exactly.  ``a, b`` are the *true* dead-zone edges of this sample (only the
  oracle may look at them), ``diag`` (length 2) receives diagnostics logged by the loop.

:func:`comp_step` dispatches on the integer ``kind`` inside the compiled loop.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

# Fault codes returned by steps and by the loop.
FAULT_NONE = 0
FAULT_COMMAND = 1
FAULT_POSITION = 2
FAULT_WEIGHTS = 3
FAULT_STATE = 4
FAULT_NAMES = {
    FAULT_NONE: "",
    FAULT_COMMAND: "non-finite EHSV command",
    FAULT_POSITION: "non-finite position",
    FAULT_WEIGHTS: "weight norm beyond bound",
    FAULT_STATE: "non-finite compensator state",
}

KIND_CONSTANT_BIAS = 0
KIND_LEAD_INTEGRAL = 1


@dataclass(frozen=True)
class Context:
    """What a compensator may know when it is built: the *identified* plant model (not
    the true, possibly drifted one), the lead controller and the sample time."""

    plant: object
    lead: object
    ts: float


@dataclass(frozen=True)
class Compensator:
    """Base class. Subclasses set ``name``, ``kind`` and ``diag_names``."""

    name: ClassVar[str] = ""
    kind: ClassVar[int] = -1
    diag_names: ClassVar[tuple] = ()
    stochastic: ClassVar[bool] = False

    def pack(self, ctx: Context, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def describe(self) -> dict:
        return dataclasses.asdict(self)


def _bias_or_default(bias, ctx):
    return float(ctx.plant.null_bias if bias is None else bias)


@dataclass(frozen=True)
class ConstantBias(Compensator):
    """The paper's classical approach (Fig. 3): ``u = r + bias``.

    ``bias`` defaults to the identified zone centre (0.6946 for the paper's model)."""

    name: ClassVar[str] = "constant-bias"
    kind: ClassVar[int] = KIND_CONSTANT_BIAS
    bias: float | None = None

    def pack(self, ctx, rng):
        return np.array([_bias_or_default(self.bias, ctx)]), np.zeros(1)


@njit(cache=True)
def constant_bias_step(p, s, r, e, a, b, diag):
    u = r + p[0]
    diag[0] = u - r
    diag[1] = 0.0
    return u, FAULT_NONE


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
    kind: ClassVar[int] = KIND_LEAD_INTEGRAL
    diag_names: ClassVar[tuple] = ("integral",)
    bias: float | None = None
    wi: float | None = None
    min_pm: float = 45.0
    i_limit: float = 1.0
    gate: bool = False
    e0: float | None = None

    def __post_init__(self):
        if self.e0 is not None and not (np.isfinite(self.e0) and self.e0 > 0):
            raise ValueError(f"compensator.e0: must be positive, got {self.e0}")
        if self.wi is not None and not (np.isfinite(self.wi) and self.wi > 0):
            raise ValueError(f"compensator.wi: must be positive, got {self.wi}")
        if not (np.isfinite(self.i_limit) and self.i_limit > 0):
            raise ValueError(f"compensator.i_limit: must be positive, got {self.i_limit}")

    def resolved_wi(self, ctx) -> float:
        from .controllers import design_integral

        return float(self.wi) if self.wi is not None else design_integral(
            ctx.plant, ctx.lead, self.min_pm)

    def resolved_e0(self, ctx) -> float:
        """0 (no gate) or the gate's error scale."""
        if not self.gate:
            return 0.0
        if self.e0 is not None:
            return float(self.e0)
        a, b = ctx.plant.edges
        return float(0.5 * (b - a) / ctx.lead.K)

    def pack(self, ctx, rng):
        p = np.array([_bias_or_default(self.bias, ctx), self.resolved_wi(ctx) * ctx.ts / 2,
                      self.i_limit, self.resolved_e0(ctx)])
        return p, np.zeros(2)  # integral, previous r


@dataclass(frozen=True)
class LeadIntegralGated(LeadIntegral):
    """``lead-integral`` with the error gate of ``nn-tracking`` (``gate = true``): the
    classical counterpart of the corrected NN, to tell what the network adds."""

    name: ClassVar[str] = "lead-integral-gated"
    gate: bool = True


@njit(cache=True)
def lead_integral_step(p, s, r, e, a, b, diag):
    g = 1.0
    if p[3] > 0.0:
        q = e / p[3]
        g = 1.0 / (1.0 + q * q)
    integ = s[0] + p[1] * g * (r + s[1])
    integ = min(max(integ, -p[2]), p[2])
    s[0] = integ
    s[1] = r
    u = r + p[0] + integ
    diag[0] = u - r
    diag[1] = integ
    return u, FAULT_NONE


# The NN compensators and the oracle / adaptive baselines live in their own modules
# (they import the base class above, hence the late import).
from .baselines import (  # noqa: E402
    KIND_ADAPTIVE,
    KIND_ORACLE,
    AdaptiveInverse,
    OracleInverse,
    adaptive_step,
    oracle_step,
)
from .nn import KIND_NN, NN_VARIANTS, nn_step  # noqa: E402


@njit(cache=True)
def comp_step(kind, p, s, r, e, a, b, diag):
    """Dispatch to the compensator step of ``kind``."""
    if kind == KIND_CONSTANT_BIAS:
        return constant_bias_step(p, s, r, e, a, b, diag)
    if kind == KIND_LEAD_INTEGRAL:
        return lead_integral_step(p, s, r, e, a, b, diag)
    if kind == KIND_NN:
        return nn_step(p, s, r, e, a, b, diag)
    if kind == KIND_ORACLE:
        return oracle_step(p, s, r, e, a, b, diag)
    if kind == KIND_ADAPTIVE:
        return adaptive_step(p, s, r, e, a, b, diag)
    return np.nan, FAULT_COMMAND


#: Registry: name -> class.  ``make_compensator`` builds from a scenario table.
COMPENSATORS: dict[str, type[Compensator]] = {
    cls.name: cls for cls in (ConstantBias, LeadIntegral, LeadIntegralGated, OracleInverse,
                              AdaptiveInverse,
                              *NN_VARIANTS)
}


def _coerce(where, key, ftype, val):
    """Check a scenario value against a dataclass field type (float/int/bool/str/None)."""
    t = str(ftype)
    if val is None:
        return None
    if "bool" in t and isinstance(val, bool):
        return val
    if "float" in t and isinstance(val, (int, float)) and not isinstance(val, bool):
        f = float(val)
        if not np.isfinite(f):
            raise ValueError(f"{where}.{key}: must be finite, got {val}")
        return f
    if "int" in t and isinstance(val, int) and not isinstance(val, bool):
        return val
    if "str" in t and isinstance(val, str):
        return val
    raise ValueError(f"{where}.{key}: expected {t.replace('| None', '').strip()}, got {val!r}")


def make_compensator(name: str, options: dict | None = None, where: str | None = None):
    """Build the compensator ``name`` from an options mapping, rejecting unknown keys and
    wrong types with a message naming the key."""
    where = where or f"compensators.{name}"
    if name not in COMPENSATORS:
        raise ValueError(f"{where}: unknown compensator {name!r} "
                         f"(known: {', '.join(sorted(COMPENSATORS))})")
    cls = COMPENSATORS[name]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kw = {}
    for key, val in (options or {}).items():
        if key not in fields:
            raise ValueError(f"{where}.{key}: unknown option (allowed: {', '.join(fields)})")
        kw[key] = _coerce(where, key, fields[key].type, val)
    try:
        return cls(**kw)
    except ValueError as exc:
        raise ValueError(str(exc).replace("compensator.", f"{where}.", 1)) from None
