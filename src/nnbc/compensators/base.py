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

from nnbc.kernels.classical import (
    FAULT_COMMAND,
    FAULT_NONE,
    FAULT_POSITION,
    FAULT_STATE,
    FAULT_WEIGHTS,
)

FAULT_NAMES = {
    FAULT_NONE: "",
    FAULT_COMMAND: "non-finite EHSV command",
    FAULT_POSITION: "non-finite position",
    FAULT_WEIGHTS: "weight norm beyond bound",
    FAULT_STATE: "non-finite compensator state",
}

#: Registry: name -> class, filled as the compensator modules are imported (every
#: subclass that sets ``name`` registers itself); ``make_compensator`` builds from it.
COMPENSATORS: dict[str, type] = {}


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

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if "name" in cls.__dict__ and cls.name:  # a class that names itself registers
            COMPENSATORS[cls.name] = cls

    def pack(self, ctx: Context, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def estimates(self, cp: np.ndarray, cs: np.ndarray) -> dict:
        """The compensator's estimates of the zone, read from its parameters ``cp`` and
        final state ``cs``: a dict with some of ``null_bias_estimate``,
        ``edge_lower_estimate``, ``edge_upper_estimate`` (command units); empty for a
        compensator that estimates nothing (the default)."""
        return {}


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
