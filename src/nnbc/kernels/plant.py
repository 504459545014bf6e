"""Compiled stages of the Hammerstein-Wiener plant (paper Section II.B): input
nonlinearity (eq. 1), linear block (eq. 2), output polynomial (eq. 3).

The stages named after the equations are the single definitions the loops compose:
:func:`eq1_dead_zone` (the continuous reading, docs/model.md) and
:func:`eq1_dead_zone_printed`; :func:`eq2_output`, :func:`eq2_row`, :func:`eq2_last_row`
(one step of the linear block in scipy.signal.lfilter's DF-II transposed form: the general
:func:`lin_step`, the order-4 fast path of the single-run loop and the lanes loop all
consist of these); :func:`eq3_quadratic` (eq. 3 by Horner's rule; :func:`_horner` is the
general polynomial)."""

from __future__ import annotations

from numba import njit

from nnbc.kernels.codes import InputNL, OutputNL


@njit(cache=True, inline="always")
def eq1_dead_zone(u, a, b):
    """Eq. (1), continuous dead zone: ``u - a`` below ``a``, 0 on ``[a, b]``, ``u - b``
    above ``b``."""
    if u < a:
        return u - a
    if u > b:
        return u - b
    return 0.0


@njit(cache=True, inline="always")
def eq1_dead_zone_printed(u, a, b):
    """Eq. (1) as printed: 0 on ``[a, b]``, ``u`` outside."""
    if a <= u <= b:
        return 0.0
    return u


@njit(cache=True, inline="always")
def eq2_output(num0, w, z0):
    """Eq. (2), DF-II transposed: the linear block's output ``x = num[0] w + z[0]``."""
    return num0 * w + z0


@njit(cache=True, inline="always")
def eq2_row(num_i, w, z_next, den_i, x):
    """Eq. (2), DF-II transposed: the new state ``z[i-1] = num[i] w + z[i] - den[i] x``."""
    return num_i * w + z_next - den_i * x


@njit(cache=True, inline="always")
def eq2_last_row(num_n, w, den_n, x):
    """Eq. (2), DF-II transposed: the last state ``z[n-1] = num[n] w - den[n] x``."""
    return num_n * w - den_n * x


@njit(cache=True, inline="always")
def eq3_quadratic(c0, c1, c2, x):
    """Eq. (3), ``y = c0 x^2 + c1 x + c2`` by Horner's rule, ``(c0 x + c1) x + c2`` (what
    :func:`_horner` computes for three coefficients: its first step ``0 x + c0`` equals
    ``c0`` for every finite ``x``, and a non-finite ``x`` faults either way)."""
    return (c0 * x + c1) * x + c2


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
    if kind == InputNL.DEADZONE:
        return eq1_dead_zone(u, a, b)
    if kind == InputNL.DEADZONE_PRINTED:
        return eq1_dead_zone_printed(u, a, b)
    if kind == InputNL.SATURATION:
        return min(max(u, par[0]), par[1])
    if kind == InputNL.PWL:
        return _pwl(par, u)
    if kind == InputNL.POLY:
        return _horner(par, u)
    return u


@njit(cache=True)
def output_nl(kind, par, x):
    """Output nonlinearity (:class:`~nnbc.kernels.codes.OutputNL`); eq. (3) is the
    polynomial."""
    if kind == OutputNL.POLY:
        return _horner(par, x)
    if kind == OutputNL.PWL:
        return _pwl(par, x)
    return x


@njit(cache=True)
def _out_slope(kind, par, x):
    if kind == OutputNL.POLY:
        acc = 0.0
        n = par.shape[0]
        for i in range(n - 1):
            acc = acc * x + par[i] * (n - 1 - i)
        return acc
    if kind == OutputNL.PWL:
        h = 1e-6 * max(1.0, abs(x))
        return (_pwl(par, x + h) - _pwl(par, x - h)) / (2 * h)
    return 1.0


@njit(cache=True)
def lin_step(num, den, z, w):
    """One step of the linear block, scipy.signal.lfilter's DF-II transposed form.

    ``z`` (length ``len(num) - 1``) is updated in place; returns ``x[k]``."""
    n = z.shape[0]
    x = eq2_output(num[0], w, z[0] if n > 0 else 0.0)
    for i in range(n - 1):
        z[i] = eq2_row(num[i + 1], w, z[i + 1], den[i + 1], x)
    if n > 0:
        z[n - 1] = eq2_last_row(num[n], w, den[n], x)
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
