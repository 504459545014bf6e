"""Position references: pulse (paper Fig. 5), sine (Fig. 6), step, chirp, CSV, and the
held-out families (docs/heldout.md): random staircase, multisine, triangle
and the flight profile of ``nnbc robustness``.

The paper gives no amplitudes or timings; the defaults here are ours and documented in
docs/model.md: pulse +1 from 1 s to 3 s and -1 from 5 s to 7 s, sine of amplitude 1 at
0.5 Hz, both 8 s long.  Each generator is a function of the time grid; :func:`make_reference`
builds one from a scenario table, checking every key.
"""

from __future__ import annotations

import inspect

import numpy as np

from nnbc.errors import InputError
from nnbc.timecolumn import check_time


def time_grid(duration: float, ts: float) -> np.ndarray:
    """The time grid of a run.

    Parameters
    ----------
    duration : float
        Length [s].
    ts : float
        Sample time [s].

    Returns
    -------
    ndarray
        ``n = round(duration / ts)`` samples ``k * ts``.
    """
    if not (np.isfinite(ts) and ts > 0):
        raise InputError(f"must be positive and finite, got {ts}", key="simulation.ts")
    if not (np.isfinite(duration) and duration > 0):
        raise InputError(f"must be positive and finite, got {duration}", key="duration")
    n = int(round(duration / ts))
    if n < 2:
        raise InputError(f"{duration} s is shorter than two samples", key="duration")
    return np.arange(n) * ts


def pulse(t, amplitude=1.0, pos_start=1.0, pos_end=3.0, neg_start=5.0, neg_end=7.0,
          period=0.0, offset=0.0):
    """``+amplitude`` on ``[pos_start, pos_end)``, ``-amplitude`` on ``[neg_start,
    neg_end)``, ``offset`` elsewhere; repeated every ``period`` s if ``period > 0``."""
    for start, end, key in ((pos_start, pos_end, "pos_end"), (neg_start, neg_end, "neg_end")):
        if not start < end:
            raise InputError(f"each pulse must start before it ends, got {key} = {end:g} <= "
                             f"{key.replace('end', 'start')} = {start:g}", key=key)
    if period < 0 or (period > 0 and max(pos_end, neg_end) > period):
        raise InputError("must be 0 (no repetition) or cover both pulses", key="period")
    tt = np.mod(t, period) if period > 0 else np.asarray(t)
    # Compare on the sample index to avoid floating-point jitter at the edges.
    out = np.full(len(tt), float(offset))
    out[(tt >= pos_start - 1e-12) & (tt < pos_end - 1e-12)] = offset + amplitude
    out[(tt >= neg_start - 1e-12) & (tt < neg_end - 1e-12)] = offset - amplitude
    return out


def sine(t, amplitude=1.0, frequency=0.5, phase_deg=0.0, offset=0.0):
    """``offset + amplitude sin(2 pi frequency t + phase)``."""
    return offset + amplitude * np.sin(2 * np.pi * frequency * np.asarray(t)
                                       + np.radians(phase_deg))


def step(t, amplitude=1.0, start=1.0, offset=0.0):
    """``offset``, then ``offset + amplitude`` from ``start`` [s]."""
    t = np.asarray(t)
    return np.where(t >= start - 1e-12, offset + amplitude, offset).astype(float)


def chirp(t, amplitude=0.5, f0=0.1, f1=10.0, t1=0.0, method="linear", offset=0.0):
    """scipy.signal.chirp from ``f0`` to ``f1`` Hz at ``t1`` (default: the end)."""
    from scipy import signal as _sig

    t = np.asarray(t)
    t1 = float(t[-1]) if t1 <= 0 else t1
    return offset + amplitude * _sig.chirp(t, f0=f0, t1=t1, f1=f1, method=method, phi=-90)


def from_csv(t, path="", time_column="t", value_column="ref"):
    """A reference read from a CSV file with a header, linearly interpolated onto ``t``
    (held constant beyond its ends)."""
    import csv

    if not path:
        raise InputError("a CSV file is required for kind 'csv'", key="path")
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise InputError(f"cannot read reference ({exc.strerror})", source=path) from None
    if not rows:
        raise InputError("empty file", source=path)
    header = [h.strip() for h in rows[0]]
    for col, key in ((time_column, "time_column"), (value_column, "value_column")):
        if col not in header:
            raise InputError(f"no column {col!r} ({key}); header is {header}", source=path)
    it, iv = header.index(time_column), header.index(value_column)
    if len(rows) < 3:
        raise InputError("need at least two data rows", source=path)
    tv = np.empty(len(rows) - 1)
    vv = np.empty(len(rows) - 1)
    for i, row in enumerate(rows[1:]):
        line = i + 2
        try:
            tv[i] = float(row[it])
            vv[i] = float(row[iv])
        except (ValueError, IndexError):
            raise InputError(f"not a number in column {time_column!r} or {value_column!r}",
                             source=f"{path}:{line}") from None
        if not (np.isfinite(tv[i]) and np.isfinite(vv[i])):
            raise InputError(f"non-finite value (sample {i})", source=f"{path}:{line}")
    check_time(tv, path, time_column, lines=range(2, len(rows) + 1))
    return np.interp(t, tv, vv)


def _dt(t) -> float:
    t = np.asarray(t)
    if len(t) < 2 or not t[1] > t[0]:
        raise InputError("needs a time grid of at least two increasing samples", key="t")
    return float(t[1] - t[0])


def staircase(t, level_min=-0.8, level_max=0.8, hold_min=1.0, hold_max=3.0, min_jump=0.05,
              start=0.5, seed=0.0):
    """A random staircase (a held-out family): 0 until ``start``, then levels drawn
    uniformly from ``[level_min, level_max]`` (each at least ``min_jump`` away from the
    previous one), each held for a time drawn uniformly from ``[hold_min, hold_max]`` s;
    levels and holds from ``numpy.random.default_rng(seed)`` (same seed, same staircase)."""
    if not level_min < level_max:
        raise InputError(f"must be below level_max = {level_max:g}", key="level_min")
    if not 0 < hold_min <= hold_max:
        raise InputError(f"need 0 < hold_min <= hold_max = {hold_max:g}", key="hold_min")
    if not start >= 0:
        raise InputError("must be >= 0", key="start")
    if not 0 <= min_jump < level_max - level_min:
        raise InputError("must be in [0, level_max - level_min)", key="min_jump")
    t = np.asarray(t, dtype=float)
    ts = _dt(t)
    n = len(t)
    rng = np.random.default_rng(int(seed))
    out = np.zeros(n)
    k = int(round(start / ts))
    prev = 0.0
    while k < n:
        level = float(rng.uniform(level_min, level_max))
        while abs(level - prev) < min_jump:
            level = float(rng.uniform(level_min, level_max))
        k1 = min(n, k + max(1, int(round(float(rng.uniform(hold_min, hold_max)) / ts))))
        out[k:k1] = level
        prev = level
        k = k1
    return out


def multisine(t, amplitude=0.5, f_min=0.1, f_max=2.0, components=6.0, seed=0.0, offset=0.0):
    """A multisine (held-out family): ``components`` sines at log-spaced frequencies in
    ``[f_min, f_max]`` Hz with random phases from ``default_rng(seed)``, scaled so that its
    largest value on ``t`` is ``amplitude`` in magnitude."""
    m = int(components)
    if m < 1:
        raise InputError("must be >= 1", key="components")
    if not 0 < f_min <= f_max:
        raise InputError(f"need 0 < f_min <= f_max = {f_max:g}", key="f_min")
    t = np.asarray(t, dtype=float)
    rng = np.random.default_rng(int(seed))
    freqs = np.geomspace(f_min, f_max, m)
    phases = rng.uniform(0.0, 2 * np.pi, m)
    x = np.zeros(len(t))
    for f, ph in zip(freqs, phases, strict=True):
        x += np.sin(2 * np.pi * f * t + ph)
    peak = float(np.max(np.abs(x)))
    return offset + (amplitude / peak if peak > 0 else 0.0) * x


def triangle(t, amplitude=0.25, frequency=0.1, offset=0.0, phase_deg=0.0):
    """A triangle (ramps up and down at ``4 amplitude frequency`` per s; scipy.signal's
    sawtooth of width 0.5), starting at ``offset - amplitude``."""
    from scipy import signal as _sig

    if not frequency > 0:
        raise InputError("must be positive", key="frequency")
    t = np.asarray(t, dtype=float)
    return offset + amplitude * _sig.sawtooth(2 * np.pi * frequency * t
                                              + np.radians(phase_deg), width=0.5)


def flight_profile(n: int, ts: float, seed: int = 0):
    """A flight-like position reference of ``n`` samples: blocks of holds, pulses and
    sines with amplitudes and timings from ``default_rng(seed)``.  Returns ``(ref, holds)``
    with ``holds`` the ``(k0, k1)`` sample ranges of the constant segments."""
    rng = np.random.default_rng(seed)
    ref = np.zeros(n)
    holds = []
    k = 0
    while k < n:
        kind = rng.choice(["hold", "pulse", "sine", "sine"])
        length = float(rng.uniform(2.0, 8.0))
        k1 = min(n, k + int(round(length / ts)))
        tt = (np.arange(k, k1) - k) * ts
        base = float(ref[k - 1]) if k else 0.0
        base = base if abs(base) <= 0.6 else 0.0
        if kind == "hold":
            ref[k:k1] = rng.uniform(-0.8, 0.8)
            holds.append((k, k1))
        elif kind == "pulse":
            amp = rng.uniform(0.3, 1.0) * rng.choice([-1.0, 1.0])
            kp = k + (k1 - k) // 2
            ref[k:kp] = base + amp if abs(base + amp) < 1.2 else base - amp
            ref[kp:k1] = base
            holds += [(k, kp), (kp, k1)]
        else:
            amp = rng.uniform(0.1, 0.6)
            f = rng.uniform(0.1, 2.0)
            ref[k:k1] = base + amp * np.sin(2 * np.pi * f * tt)
        k = k1
    return ref, holds


def flight(t, seed=0.0):
    """The flight profile of ``nnbc robustness`` (:func:`flight_profile`) as a reference
    kind on the grid ``t``."""
    t = np.asarray(t, dtype=float)
    return flight_profile(len(t), _dt(t), int(seed))[0]


REFERENCES = {"pulse": pulse, "sine": sine, "step": step, "chirp": chirp, "csv": from_csv,
              "staircase": staircase, "multisine": multisine, "triangle": triangle,
              "flight": flight}


def reference_options(kind: str) -> dict:
    """Option names and defaults of the reference ``kind``."""
    sig = inspect.signature(REFERENCES[kind])
    return {k: p.default for k, p in list(sig.parameters.items())[1:]}


#: The frequency options [Hz] of each reference kind: at or above the Nyquist frequency
#: 1/(2 Ts) the sampled reference aliases (a 6 kHz sine at Ts = 1e-4 s is a 4 kHz one).
NYQUIST_KEYS = {"sine": ("frequency",), "chirp": ("f0", "f1"), "multisine": ("f_max",),
                "triangle": ("frequency",)}


def _check_nyquist(t, kind: str, opts: dict, where: str) -> None:
    t = np.asarray(t, dtype=float)
    if len(t) < 2 or not t[1] > t[0]:
        return
    nyq = 0.5 / float(t[1] - t[0])
    for key in NYQUIST_KEYS.get(kind, ()):
        f = opts.get(key)
        if isinstance(f, (int, float)) and abs(f) >= nyq:
            raise InputError(f"{f:g} Hz is {'at' if abs(f) == nyq else 'above'} the "
                             f"Nyquist frequency {nyq:g} Hz (1/(2 Ts)): the sampled "
                             "reference would alias; use a lower frequency or a smaller "
                             "plant.ts", key=f"{where}.{key}")


def make_reference(t, kind: str, options: dict | None = None, where: str = "reference",
                   **kw):
    """Evaluate a position reference on a time grid.

    Parameters
    ----------
    t : ndarray
        Time grid [s] (:func:`time_grid`).
    kind : str
        A key of :data:`REFERENCES` (``"pulse"``, ``"sine"``, ...).
    options : dict, optional
        The reference's options (see its function in this module), as a scenario table.
    where : str
        The key path named in error messages.
    **kw
        Further options, as keywords (``make_reference(t, "sine", amplitude=0.5)``, as
        :func:`nnbc.make_compensator`); a keyword wins over the same key in ``options``.

    Returns
    -------
    ndarray
        One value per sample of ``t``.
    """
    if kind not in REFERENCES:
        raise InputError(f"unknown reference {kind!r} "
                         f"(known: {', '.join(REFERENCES)})", key=f"{where}.kind")
    allowed = reference_options(kind)
    options = {**(options or {}), **kw}
    kw = {}
    for key, val in options.items():
        if key not in allowed:
            raise InputError(f"unknown option for {kind} "
                             f"(allowed: {', '.join(allowed)})", key=f"{where}.{key}")
        default = allowed[key]
        if isinstance(default, str):
            if not isinstance(val, str):
                raise InputError(f"expected a string, got {val!r}", key=f"{where}.{key}")
        else:
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                raise InputError(f"expected a number, got {val!r}", key=f"{where}.{key}")
            if not np.isfinite(val):
                raise InputError(f"must be finite, got {val}", key=f"{where}.{key}")
            val = float(val)
        kw[key] = val
    _check_nyquist(t, kind, {**allowed, **kw}, where)
    try:
        out = REFERENCES[kind](t, **kw)
    except ValueError as exc:
        if isinstance(exc, InputError) and exc.source is None:
            raise exc.located(key_prefix=where) from None
        # about another file (a CSV reference: "ref.csv:3: ..."): that text is the reason
        raise InputError(str(exc), key=where) from None
    out = np.ascontiguousarray(out, dtype=np.float64)
    if not np.all(np.isfinite(out)):
        k = int(np.flatnonzero(~np.isfinite(out))[0])
        raise InputError(f"non-finite reference at t = {t[k]:.6g} s", key=where)
    return out
