"""Number formatting of the markdown reports (report.md, heldout.md, the NN sections):
one rule for every table, docs/outputs.md "Numbers in the reports".

Only markdown and terminal tables go through here; CSV and JSON files keep the full
values (``repr`` of the float), so nothing here changes a data file."""

from __future__ import annotations

import math

#: An error or metric whose magnitude is below this is solver noise (a steady state the
#: loop reached exactly, up to rounding): printed as ``<1e-9``.
NOISE_FLOOR = 1e-9
#: A standard deviation at most this fraction of the mean is rounding noise between
#: identical runs (a deterministic compensator over seeds): no ``±`` part is printed.
STD_REL = 1e-12


def num(v, sig: int = 3, floor: float | None = None) -> str:
    """``v`` with ``sig`` significant figures, trailing zeros kept (``0.120``, ``1.00``,
    ``3.25e+03``); ``-`` for None or a non-finite number; an int as it is.  With
    ``floor`` (for errors and metrics, not for estimates that may legitimately be small)
    a magnitude in (0, floor) prints as ``<floor`` (``<1e-09`` as ``<1e-9``)."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return str(v)
    v = float(v)
    if not math.isfinite(v):
        return "-"
    if v == 0.0:
        return "0"
    if floor is not None and abs(v) < floor:
        return "<" + _short(floor)
    s = f"{v:#.{sig}g}"
    return s[:-1] if s.endswith(".") else s


def _short(x: float) -> str:
    """``1e-09`` -> ``1e-9``."""
    m, _, e = f"{x:g}".partition("e")
    return m + ("e" + str(int(e)) if e else "")


def pm(v, std=None, sig: int = 3, floor: float | None = None) -> str:
    """``mean ± std`` (the std with two significant figures); no ``±`` part when ``std``
    is None, zero, at most :data:`STD_REL` of ``|v|`` (identical runs up to rounding) or,
    with ``floor``, below the floor."""
    s = num(v, sig, floor)
    if s == "-" or std is None or not math.isfinite(float(std)):
        return s
    std = float(std)
    if std <= STD_REL * abs(float(v)) or (floor is not None and std < floor) or std == 0.0:
        return s
    return f"{s} ± {num(std, 2)}"


def err(v, sig: int = 3) -> str:
    """An error or metric: :func:`num` with the :data:`NOISE_FLOOR`."""
    return num(v, sig, NOISE_FLOOR)
