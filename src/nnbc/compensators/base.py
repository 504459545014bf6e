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

from nnbc.errors import InputError
from nnbc.kernels.records import NO_NN


def rest_error_scale(ctx: "Context") -> float:
    """The constant-bias loop's worst rest error, half the identified zone width over the
    lead gain (0.0155 for the paper's model and lead): the default error scale ``e0`` of
    the gated laws (``nn-tracking``, ``lead-integral-gated``, ``adaptive-inverse``)."""
    a, b = ctx.plant.edges
    return float(0.5 * (b - a) / ctx.lead.K)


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

    #: Registry name (setting it registers the class in :data:`COMPENSATORS`).
    name: ClassVar[str] = ""
    #: The compiled step it runs (:class:`~nnbc.kernels.codes.Kind`).
    kind: ClassVar[int] = -1
    #: Names of the two logged diagnostics (the first is always ``u - r``).
    diag_names: ClassVar[tuple] = ()
    #: Whether its initial state is random (then it runs every seed of a scenario).
    stochastic: ClassVar[bool] = False
    #: Why it cannot be exported to C / an FMU ("" if it can): the export's allow-list.
    not_exportable: ClassVar[str] = ""

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if "name" in cls.__dict__ and cls.name:  # a class that names itself registers
            COMPENSATORS[cls.name] = cls

    def pack(self, ctx: Context, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """The compiled step's flat parameter array and initial state, for the context
        ``ctx`` (random initial weights from ``rng``)."""
        raise NotImplementedError

    def kernel_settings(self, cp: np.ndarray):
        """The named settings record the compiled loops take besides ``cp``
        (:class:`~nnbc.kernels.records.NNSettings`; compensators without one get
        :data:`~nnbc.kernels.records.NO_NN`)."""
        return NO_NN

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
            raise InputError(f"must be finite, got {val}", key=f"{where}.{key}")
        return f
    if "int" in t and isinstance(val, int) and not isinstance(val, bool):
        return val
    if "str" in t and isinstance(val, str):
        return val
    raise InputError(f"expected {t.replace('| None', '').strip()}, got {val!r}",
                     key=f"{where}.{key}")


def make_compensator(name: str, options: dict | None = None, *, where: str | None = None,
                     **kw):
    """Build a registered compensator from its options.

    Parameters
    ----------
    name : str
        A key of :data:`COMPENSATORS` (``"constant-bias"``, ``"nn-tracking-sigma"``, ...).
    options : dict, optional
        Option name -> value (a scenario table); values are type-checked.
    where : str, optional
        The key path named in errors (default ``compensators.<name>``).
    **kw
        Further options, as keywords (``make_compensator("nn-tracking", sigma=0.1)``).

    Returns
    -------
    Compensator
        The frozen, validated configuration.

    Raises
    ------
    InputError
        Unknown compensator, unknown option, wrong type or value; the key is named.
    """
    where = where or f"compensators.{name}"
    options = {**(options or {}), **kw}
    if name not in COMPENSATORS:
        raise InputError(f"unknown compensator {name!r} "
                         f"(known: {', '.join(sorted(COMPENSATORS))})", key=where)
    cls = COMPENSATORS[name]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kw = {}
    for key, val in (options or {}).items():
        if key not in fields:
            raise InputError(f"unknown option (allowed: {', '.join(fields)})", key=f"{where}.{key}")
        kw[key] = _coerce(where, key, fields[key].type, val)
    try:
        return cls(**kw)
    except InputError as exc:
        raise exc.rooted(where) from None
