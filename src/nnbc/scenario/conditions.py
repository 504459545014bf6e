"""Conditions: what the environment and the faults do to a run (the ``[conditions.NAME]``
tables of a scenario, and ``simulate(..., condition={...})``).

:class:`Condition` is a typed record with one field per key of
:data:`nnbc.model.environment.KEYS` (the one table of the keys, their types and units):
``None`` means "not given" (the model's default applies), ``offset`` defaults to 0.
:meth:`Condition.from_values` checks a mapping exactly as a scenario file is checked (an
unknown key, a wrong type or an impossible value raises an
:class:`~nnbc.errors.InputError` naming the key); :meth:`Condition.inputs` gives the
:class:`~nnbc.model.environment.ConditionInputs` of a run on a time grid.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from nnbc.errors import InputError
from nnbc.model import environment as _env
from nnbc.model.environment import ConditionInputs

__all__ = ["Condition", "ConditionInputs", "CONDITION_KEYS", "check_value"]

#: Condition key -> its Python type (``float``, ``int`` or ``str``).
CONDITION_KEYS = {k: typ for k, (typ, _) in _env.KEYS.items()}


def check_value(key: str, val, typ, error=InputError, **where):
    """``val`` checked against ``typ`` (``float``: a finite number, ``int``: an integer,
    ``str``); returns it converted.  A mismatch raises ``error(reason, key=key, **where)``."""
    def bad(reason):
        return error(reason, key=key, **where)

    if typ is float:
        if isinstance(val, bool) or not isinstance(val, (int, float, np.integer, np.floating)):
            raise bad(f"expected a number, got {val!r}")
        if not math.isfinite(val):
            raise bad(f"must be finite, got {val}")
        return float(val)
    if typ is int:
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)):
            raise bad(f"expected an integer, got {val!r}")
        return int(val)
    if typ is str:
        if not isinstance(val, str):
            raise bad(f"expected a string, got {val!r}")
        return val
    raise AssertionError(typ)


def _fields():
    out = [("name", str, dataclasses.field(default="condition"))]
    for k, (typ, _help) in _env.KEYS.items():
        default = 0.0 if k == "offset" else None
        out.append((k, typ if k == "offset" else typ | None,
                    dataclasses.field(default=default)))
    return out


def _doc() -> str:
    lines = ["A scenario condition: one typed field per condition key (None: not given).",
             "", "Parameters", "----------", "name : str", "    The condition's name."]
    for k, (typ, help_) in _env.KEYS.items():
        lines += [f"{k} : {typ.__name__}{'' if k == 'offset' else ', optional'}",
                  f"    {help_}."]
    return "\n".join(lines)


def _values(self) -> dict:
    """Every key given (``offset`` always), as a scenario file writes them."""
    out = {}
    for k in _env.KEYS:
        v = getattr(self, k)
        if v is not None:
            out[k] = v
    return out


def _from_values(cls, name: str = "condition", values: dict | None = None,
                 key_prefix: str | None = None, **where) -> Condition:
    """A checked :class:`Condition` from a mapping ``key -> value``; errors name the key
    (prefixed by ``key_prefix``, e.g. ``"conditions.hot"``) and carry ``where``'s
    ``source``."""
    values = dict(values or {})
    vals = {}
    for k, v in values.items():
        full = f"{key_prefix}.{k}" if key_prefix else k
        if k not in CONDITION_KEYS:
            raise InputError(f"unknown key (allowed: {', '.join(CONDITION_KEYS)})",
                             key=full, **where)
        vals[k] = check_value(full, v, CONDITION_KEYS[k], **where)
    try:
        _env.validate(vals)
    except InputError as exc:
        raise exc.located(where.get("source"), key_prefix) from None
    return cls(name=name, **vals)


def _edges(self, plant, t: np.ndarray):
    """True dead-zone edges per sample under this condition."""
    vals = self.values
    a, b = plant.edges
    return _env.true_edges(vals, a, b, _env.zone_shift(vals, t))


def _inputs(self, plant, t: np.ndarray, noise_std: float = 0.0,
            u_limits=None) -> ConditionInputs:
    """The :class:`~nnbc.model.environment.ConditionInputs` of a run on the time grid ``t``
    (``noise_std`` and ``u_limits``: the scenario's, which the condition's own keys
    replace)."""
    return _env.condition_inputs(self.values, plant, t, noise_std, u_limits)


#: The typed condition record (fields: ``name`` and every key of
#: :data:`nnbc.model.environment.KEYS`).
Condition = dataclasses.make_dataclass(
    "Condition", _fields(), frozen=True,
    namespace={"values": property(_values), "from_values": classmethod(_from_values),
               "edges": _edges, "inputs": _inputs, "__doc__": _doc()})
Condition.__module__ = __name__
