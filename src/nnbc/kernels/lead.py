"""Compiled step of the discrete lead controller (Tustin, DF-II transposed)."""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def lead_tustin(b0, b1, a1, z, e):
    """The lead ``C(z) = (b0 + b1 z^-1) / (1 + a1 z^-1)``, one sample: returns
    ``(r, z_next)``, ``r = b0 e + z``, ``z_next = b1 e - a1 r``."""
    r = b0 * e + z
    return r, b1 * e - a1 * r


@njit(cache=True)
def lead_step(b0, b1, a1, z, e):
    """:func:`lead_tustin` on a state array ``z`` (length 1, updated in place); returns
    ``r``."""
    r, zn = lead_tustin(b0, b1, a1, z[0], e)
    z[0] = zn
    return r
