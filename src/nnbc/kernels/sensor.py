"""Compiled stages of the loop around the plant: LVDT measurement, command limits, valve
hysteresis, running metric sums (docs/model.md, loop ordering; docs/robustness.md)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def measure(y, noise, quant, hold, last):
    """The measured position: ``y + noise``, rounded to steps of ``quant`` if ``quant >
    0``; where ``hold`` is set (sensor dropout) the last measurement, if there is one
    (``last`` is NaN before the first)."""
    if hold and last == last:
        return last
    ym = y + noise
    if quant > 0.0:
        ym = quant * np.floor(ym / quant + 0.5)
    return ym


@njit(cache=True, inline="always")
def clip_command(u, lo, hi):
    """The EHSV command limited to ``[lo, hi]``."""
    if u < lo:
        return lo
    if u > hi:
        return hi
    return u


@njit(cache=True, inline="always")
def hysteresis_play(u, prev, width):
    """Valve hysteresis, a play operator of ``width``: ``clip(prev, u - width/2, u +
    width/2)`` (``prev`` NaN: none yet, the output is ``u``)."""
    if prev == prev:
        return min(max(prev, u - 0.5 * width), u + 0.5 * width)
    return u


@njit(cache=True, inline="always")
def accumulate_error(et, s_abs, s_sq, s_max):
    """Running sums of the true tracking error ``et = ref - y``: ``(sum |e|, sum e^2,
    max |e|)``."""
    ae = abs(et)
    return s_abs + ae, s_sq + et * et, ae if ae > s_max else s_max


@njit(cache=True, inline="always")
def accumulate_command(u, u_prev, s_u2, s_tv):
    """Running sums of the command: ``(sum u^2, total variation sum |u - u_prev|)``
    (``u_prev`` NaN: no previous command)."""
    if u_prev == u_prev:
        s_tv = s_tv + abs(u - u_prev)
    return s_u2 + u * u, s_tv
