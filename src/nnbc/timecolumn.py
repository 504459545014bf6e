"""Checks of a data file's time column (shared by the CSV reference reader
:func:`nnbc.scenario.references.from_csv` and the identification data reader
:mod:`nnbc.identify.data`; a utility module, importable from every layer).

A time column must increase strictly; with a sample time ``ts`` every step must equal
``ts`` within ``1e-6 ts`` plus the rounding of the values as they were written (half a
unit of the last printed digit of each of the two times, for a text file, but no coarser
than 90 % of the column's times are written; a few ulps for binary floats; at most a
quarter of ``ts`` together), and the whole span must equal ``(n - 1) ts`` within the same
relative tolerance (a slightly wrong ``ts`` that no single step reveals).
"""

from __future__ import annotations

import re

import numpy as np

from nnbc.errors import InputError

#: Relative tolerance of a time step against the sample time.
RTOL = 1e-6

_NUM = re.compile(r"^\s*[+-]?(\d*)(?:\.(\d*))?(?:[eE]([+-]?\d+))?\s*$")


def text_rounding(texts) -> np.ndarray:
    """Half a unit of the last written digit of each number in ``texts`` ("0.25" ->
    0.005, "1e-4" -> 5e-5, "12" -> 0.5); 0 for text that is not a plain decimal."""
    out = np.zeros(len(texts))
    for i, s in enumerate(texts):
        m = _NUM.match(s)
        if m and (m.group(1) or m.group(2)):
            out[i] = 0.5 * 10.0 ** (int(m.group(3) or 0) - len(m.group(2) or ""))
    return out


def check_time(t, source, key: str = "time", *, ts: float | None = None,
               lines=None, rounding=None) -> str | None:
    """Check a time column ``t``.

    Parameters
    ----------
    t : array_like
        The times, one per sample.
    source, key : str
        The file and the column, for the message.
    ts : float, optional
        The sample time the samples are assumed to have; ``None`` checks only that the
        times increase strictly.
    lines : sequence of int, optional
        The file's line number of each sample (named in the message; default: none).
    rounding : array_like, optional
        The rounding of each time as written (:func:`text_rounding`); default: that of
        the array's float type.

    Returns
    -------
    str or None
        ``None`` when the spacing is ``ts``, otherwise the reason (the first offending
        step: its line, sample, the step found and ``ts``); the caller raises it or,
        where that is allowed, warns.

    Raises
    ------
    nnbc.errors.InputError
        Non-finite times, or times that do not increase strictly (not samples of one
        record in order, whatever ``ts``).
    """
    raw = np.asarray(t)
    eps = float(np.finfo(raw.dtype).eps) if raw.dtype.kind == "f" else 0.0
    t = np.asarray(raw, dtype=np.float64).reshape(-1)

    def where(i: int) -> str:
        return (f"line {lines[i]}, sample {i}" if lines is not None else f"sample {i}")

    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise InputError(f"non-finite time at {where(int(bad[0]))}", source=source, key=key)
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(f"time column must increase strictly ({where(i)}: "
                         f"{t[i]:.10g} after {t[i - 1]:.10g})", source=source, key=key)
    if ts is None or t.size < 2:
        return None
    r = np.zeros(t.size)
    if rounding is not None:
        # a round time ("0", "10", "1.5") looks coarser than it was written (trailing
        # zeros dropped): no time of a column is taken as rounded more coarsely than
        # 90 % of its times are
        r = np.asarray(rounding, dtype=float)
        r = np.minimum(r, np.quantile(r, 0.9))
    r = r + 2.0 * eps * np.abs(t)
    # the rounding allowed is at most a quarter step: times written too coarsely to
    # tell one step from two (an integer "399" may be exact or rounded) still show a
    # dropped sample
    tol = RTOL * ts + np.minimum(r[1:] + r[:-1], 0.25 * ts)
    bad = np.flatnonzero(np.abs(d - ts) > tol)
    if bad.size:
        i = int(bad[0]) + 1
        what = ("a gap or a dropped sample" if d[i - 1] > 1.5 * ts else
                "a wrong --ts" if bad.size == d.size else "an irregular step")
        return (f"time step {d[i - 1]:.10g} at {where(i)} is not --ts {ts:g} "
                f"({what}; {bad.size} of {d.size} steps differ)")
    span, n = t[-1] - t[0], t.size - 1
    if abs(span - n * ts) > RTOL * n * ts + min(r[0] + r[-1], 0.25 * ts):
        return (f"time column spans {span:.10g} s over {n} steps, a mean step of "
                f"{span / n:.10g}, not --ts {ts:g}")
    return None
