"""Compiled stages of the Hammerstein-Wiener plant: input nonlinearity (eq. 1), linear
block (eq. 2), output polynomial (eq. 3)."""

from __future__ import annotations

from numba import njit


# ====================================================================== kernels
@njit(cache=True)
def _pwl(par, x):
    n = par.shape[0] // 2
    if x <= par[0]:
        i = 0
    elif x >= par[n - 1]:
        i = n - 2
    else:
        i = 0
        while par[i + 1] < x:
            i += 1
    x0 = par[i]
    x1 = par[i + 1]
    y0 = par[n + i]
    y1 = par[n + i + 1]
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0)


@njit(cache=True)
def _horner(par, x):
    acc = 0.0
    for c in par:
        acc = acc * x + c
    return acc


@njit(cache=True)
def input_nl(kind, par, u, a, b):
    """Input nonlinearity; for the dead zones the edges ``a, b`` are given per call
    (time-varying edges), ``par`` is used by the other kinds."""
    if kind == 1:  # continuous dead zone
        if u < a:
            return u - a
        if u > b:
            return u - b
        return 0.0
    if kind == 2:  # eq. (1) as printed
        if a <= u <= b:
            return 0.0
        return u
    if kind == 3:
        return min(max(u, par[0]), par[1])
    if kind == 4:
        return _pwl(par, u)
    if kind == 5:
        return _horner(par, u)
    return u


@njit(cache=True)
def output_nl(kind, par, x):
    if kind == 1:
        return _horner(par, x)
    if kind == 2:
        return _pwl(par, x)
    return x


@njit(cache=True)
def _out_slope(kind, par, x):
    if kind == 1:
        acc = 0.0
        n = par.shape[0]
        for i in range(n - 1):
            acc = acc * x + par[i] * (n - 1 - i)
        return acc
    if kind == 2:
        h = 1e-6 * max(1.0, abs(x))
        return (_pwl(par, x + h) - _pwl(par, x - h)) / (2 * h)
    return 1.0


@njit(cache=True)
def lin_step(num, den, z, w):
    """One step of the linear block, scipy.signal.lfilter's DF-II transposed form.

    ``z`` (length ``len(num) - 1``) is updated in place; returns ``x[k]``."""
    n = z.shape[0]
    x = num[0] * w + (z[0] if n > 0 else 0.0)
    for i in range(n - 1):
        z[i] = num[i + 1] * w + z[i + 1] - den[i + 1] * x
    if n > 0:
        z[n - 1] = num[n] * w - den[n] * x
    return x


@njit(cache=True)
def open_loop_kernel(in_kind, in_par, num, den, out_kind, out_par, z, u, a, b, y, x, w):
    """Open-loop simulation: fills ``y, x, w`` for the command sequence ``u`` with
    per-step dead-zone edges ``a, b``; ``z`` is the linear state (in/out)."""
    for k in range(u.shape[0]):
        wk = input_nl(in_kind, in_par, u[k], a[k], b[k])
        xk = lin_step(num, den, z, wk)
        w[k] = wk
        x[k] = xk
        y[k] = output_nl(out_kind, out_par, xk)
