"""A numpy oracle of the dead zone of eq. (1) and of its right inverse, independent of the
compiled plant kernel (``nnbc.kernels.plant.input_nl``), for the property tests."""

import numpy as np


def deadzone(u, a: float, b: float, form: str = "continuous"):
    """The dead zone of eq. (1): ``continuous`` (``u - a`` below ``a``, 0 inside, ``u - b``
    above ``b``) or ``printed`` (``u`` outside the zone)."""
    u = np.asarray(u, dtype=float)
    if form == "continuous":
        return np.where(u < a, u - a, np.where(u > b, u - b, 0.0))
    if form == "printed":
        return np.where((u >= a) & (u <= b), 0.0, u)
    raise ValueError(f"deadzone form: expected 'continuous' or 'printed', got {form!r}")


def deadzone_inverse(w, a: float, b: float, form: str = "continuous"):
    """A right inverse of :func:`deadzone`: a command ``u`` with ``D(u) = w``.

    ``continuous``: ``b + w`` for ``w > 0``, ``a + w`` for ``w < 0``, the zone centre for
    ``w = 0``.  ``printed``: ``u = w`` where ``w`` is in the range of ``D`` (``w < a``,
    ``w > b`` or ``w = 0``, then the centre); ``ValueError`` for values ``D`` never takes.

    In floating point ``D(D^-1(w)) = fl(fl(b + w) - b)`` equals ``w`` up to two roundings
    (at most half an ulp of the command plus half an ulp of ``w``); it is exact when
    ``b + w`` is representable, e.g. for dyadic ``w, a, b`` of moderate size.  Exact
    equality for every float cannot hold: ``w`` below half an ulp of ``b`` is lost in
    ``b + w``."""
    if not a < b:
        raise ValueError(f"deadzone_inverse: need a < b, got a = {a}, b = {b}")
    w = np.asarray(w, dtype=float)
    c = 0.5 * (a + b)
    if form == "continuous":
        return np.where(w > 0, b + w, np.where(w < 0, a + w, c))
    if form == "printed":
        bad = (w != 0) & (w >= a) & (w <= b)
        if np.any(bad):
            v = float(np.asarray(w)[bad].flat[0]) if w.ndim else float(w)
            raise ValueError(f"deadzone_inverse: {v} is not in the range of the printed "
                             f"dead zone [{a}, {b}]")
        return np.where(w == 0, c, w)
    raise ValueError(f"deadzone form: expected 'continuous' or 'printed', got {form!r}")
