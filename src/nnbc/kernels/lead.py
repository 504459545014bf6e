"""Compiled step of the discrete lead controller."""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def lead_step(b0, b1, a1, z, e):
    """One step of the discrete lead; ``z`` (length 1) updated in place; returns ``r``."""
    r = b0 * e + z[0]
    z[0] = b1 * e - a1 * r
    return r
