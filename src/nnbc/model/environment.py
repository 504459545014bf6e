"""Environment and fault models: how the true null bias moves, and what the sensor and the
command path do to the loop (see docs/robustness.md).

Null-bias (dead-zone centre) model
----------------------------------
The true dead zone keeps its identified width; its centre moves by

    shift(t) = offset + K_T (T(t) - T_REF) + K_P (p(t) - 1) + creep(t)

in the model's command units, with

* ``T`` the fluid temperature [degC], ``T_REF = 40 degC`` the (assumed) temperature at
  which the paper's model was identified;
* ``p`` the supply pressure relative to nominal (1 = nominal);
* ``creep(t) = creep_rate * max(0, t - creep_start)``: slow wear (e.g. a clogging pilot
  filter), in command units per second.

Coefficients (servo-valve figures in ../shared/notes/deadzone-compensation.md section 4):

* null shift 2-3 % of rated current per 55 K (one manual: 0.03 %/degF = 2.97 %/55 K):
  ``K_T = 2.5 % / 55 K`` (the middle of the range);
* null shift about +-2 % over 80-110 % of nominal supply pressure: ``K_P = 2 % per 20 %``
  of supply pressure, i.e. 0.1 rated per unit relative pressure (-2 % at 80 %, +1 % at
  110 %; the sign of the shift is valve specific and taken positive here);
* hysteresis below 2-3 % of rated current (one measured loop: 5 %): :data:`HYSTERESIS_TYPICAL`.

**Rated-current assumption.**  The paper does not state its command units.  We take one
command unit as the valve's rated current (``U_RATED = 1.0``): the paper's commands span
about +-1 around the null bias in the pulse and sine experiments, and with this choice a
thermal excursion over the flight envelope of the fluid (about 20 -> 130 degC, 110 K) moves
the centre by 0.05, half the identified zone width, which the notes call a realistic
excursion at this model's scale.  Every percentage above is multiplied by ``U_RATED``.

Direction-dependent edges (hysteresis) are the kernel's play operator of width ``h`` on
the command: for a rising command the zone appears at ``[a + h/2, b + h/2]``, for a
falling one at ``[a - h/2, b - h/2]``.

Profiles are plain functions of the time grid; :func:`condition_inputs` turns a scenario
condition into a :class:`ConditionInputs` record: the per-sample arrays and options of
:func:`nnbc.sim.simulate.simulate` and the list of the events it injects (recorded in each
result's ``meta["events"]``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from nnbc.errors import InputError

#: Rated current in model command units (assumption, see the module docstring).
U_RATED = 1.0
#: Temperature at which the identified zone holds [degC] (assumption).
T_REF = 40.0
#: Null shift per kelvin: 2.5 % of rated current per 55 K.
K_T = 0.025 * U_RATED / 55.0
#: Null shift per unit of relative supply pressure: 2 % of rated per 20 % of pressure.
K_P = 0.02 * U_RATED / 0.20
#: Typical valve hysteresis (loop width), 3 % of rated current.
HYSTERESIS_TYPICAL = 0.03 * U_RATED
#: Plausible fluid temperatures [degC]; outside them the linear model is not credible.
T_RANGE = (-60.0, 200.0)
#: Plausible relative supply pressures.
P_RANGE = (0.05, 2.0)
#: Largest constant offset [command units] and creep rate [command units per s] accepted.
MAX_SHIFT = 1.0 * U_RATED


def null_shift(temperature=T_REF, pressure=1.0):
    """Shift of the dead-zone centre [command units] at fluid temperature ``temperature``
    [degC] and relative supply pressure ``pressure`` (scalars or arrays)."""
    return K_T * (np.asarray(temperature, dtype=float) - T_REF) + K_P * (
        np.asarray(pressure, dtype=float) - 1.0)


# ------------------------------------------------------------------------- profiles
def ramp(t, v0: float, v1: float, t0: float, t1: float):
    """``v0`` before ``t0``, linear to ``v1`` at ``t1``, ``v1`` after (a thermal ramp)."""
    t = np.asarray(t, dtype=float)
    if t1 <= t0:
        return np.where(t < t0, v0, v1).astype(float)
    dt = t1 - t0
    s = np.clip(t - t0, 0.0, dt) / dt  # clipped first: no overflow for a tiny dt
    return v0 + (v1 - v0) * s


def step(t, v0: float, v1: float, t_step: float):
    """``v0`` before ``t_step``, ``v1`` from it on (a sudden supply-pressure change)."""
    t = np.asarray(t, dtype=float)
    return np.where(t >= t_step - 1e-12, v1, v0).astype(float)


def creep(t, rate: float, start: float = 0.0):
    """``rate * max(0, t - start)``: slow drift (wear), command units per second."""
    t = np.asarray(t, dtype=float)
    return rate * np.maximum(0.0, t - start)


def windows(n: int, ts: float, start: float, length_s: float, period: float = 0.0):
    """Sample windows ``[(k0, k1), ...]`` of ``length_s`` seconds from ``start``, repeated
    every ``period`` s (0: once), inside ``n`` samples."""
    out = []
    if length_s <= 0 or start < 0:
        return out
    t_end = n * ts
    t0 = start
    while t0 < t_end - 0.5 * ts:
        k0 = int(round(t0 / ts))
        k1 = min(n, k0 + max(1, int(round(length_s / ts))))
        if k0 < n:
            out.append((k0, k1))
        if period <= 0:
            break
        t0 += period
    return out


def dropout_mask(n: int, ts: float, start: float, length_ms: float, period: float = 0.0):
    """Boolean mask (True = position measurement held) and its windows."""
    mask = np.zeros(n, dtype=np.bool_)
    wins = windows(n, ts, start, length_ms * 1e-3, period)
    for k0, k1 in wins:
        mask[k0:k1] = True
    return mask, wins


def spikes(n: int, ts: float, time: float, amplitude: float, samples: int = 1,
           period: float = 0.0):
    """Additive measurement spikes of ``amplitude`` lasting ``samples`` samples."""
    sig = np.zeros(n)
    wins = windows(n, ts, time, samples * ts, period)
    for k0, k1 in wins:
        sig[k0:k1] = amplitude
    return sig, wins


# ------------------------------------------------------------------ dead zone pair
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


# ------------------------------------------------------------------- conditions
#: Scenario keys of ``[conditions.NAME]`` tables: key -> (type, unit/help).
KEYS = {
    "offset": (float, "constant shift of the true zone [command units]"),
    "temperature": (float, "fluid temperature at the start [degC]; default T_REF"),
    "temperature_end": (float, "fluid temperature at the end of the ramp [degC]"),
    "temperature_ramp_start": (float, "start of the thermal ramp [s]; default 0"),
    "temperature_ramp_end": (float, "end of the thermal ramp [s]; default: end of the run"),
    "pressure": (float, "relative supply pressure (1 = nominal)"),
    "pressure_step": (float, "relative supply pressure after the step"),
    "pressure_step_time": (float, "time of the supply-pressure step [s]"),
    "creep_rate": (float, "null-bias creep [command units per s]"),
    "creep_start": (float, "start of the creep [s]; default 0"),
    "hysteresis": (float, "valve hysteresis loop width [command units]; 0 = off"),
    "noise_std": (float, "LVDT white-noise standard deviation [position]; "
                         "replaces plant.noise_std"),
    "quantization": (float, "LVDT quantisation step [position]; 0 = none"),
    "u_min": (float, "command saturation, lower [command units]; replaces plant.u_min"),
    "u_max": (float, "command saturation, upper [command units]; replaces plant.u_max"),
    "dropout_start": (float, "start of the sensor dropout [s]"),
    "dropout_ms": (float, "dropout length: position held for this many ms"),
    "dropout_period": (float, "repeat the dropout every this many s; 0 = once"),
    "spike_time": (float, "time of the measurement spike [s]"),
    "spike_amplitude": (float, "spike height [LVDT units]"),
    "spike_samples": (int, "spike length in samples; default 1"),
    "width_scale": (float, "true zone width over the identified one, scaled about the "
                           "shifted centre (1 = identified width); the identified model "
                           "the compensators are built from stays nominal"),
}

#: Accepted range of ``width_scale``.
WIDTH_SCALE_RANGE = (0.05, 10.0)

_NONNEG = ("hysteresis", "noise_std", "quantization", "temperature_ramp_start",
           "temperature_ramp_end", "creep_start", "dropout_start", "dropout_period",
           "spike_time", "pressure_step_time")


def validate(vals: dict) -> None:
    """Check the values of one condition (types already checked); raise ``ValueError``
    whose message starts with the offending key."""
    for k in _NONNEG:
        if k in vals and vals[k] < 0:
            raise InputError(f"must be >= 0, got {vals[k]}", key=k)
    for k in ("offset", "creep_rate"):
        if k in vals and abs(vals[k]) > MAX_SHIFT:
            raise InputError(f"|{k}| must be at most {MAX_SHIFT:g} (the rated current, "
                             f"in command units{' per s' if k == 'creep_rate' else ''}), "
                             f"got {vals[k]}", key=k)
    for k in ("temperature", "temperature_end"):
        if k in vals and not T_RANGE[0] <= vals[k] <= T_RANGE[1]:
            raise InputError(f"{vals[k]} degC is outside the modelled range "
                             f"[{T_RANGE[0]:g}, {T_RANGE[1]:g}] degC", key=k)
    for k in ("pressure", "pressure_step"):
        if k in vals and not P_RANGE[0] <= vals[k] <= P_RANGE[1]:
            raise InputError(f"relative supply pressure {vals[k]} is outside "
                             f"[{P_RANGE[0]:g}, {P_RANGE[1]:g}]", key=k)
    pairs = (("temperature_end", "temperature_ramp_start", "temperature_ramp_end"),
             ("pressure_step", "pressure_step_time"), ("creep_rate", "creep_start"),
             ("dropout_ms", "dropout_start", "dropout_period"),
             ("spike_amplitude", "spike_time", "spike_samples"))
    for group in pairs:
        lead, *deps = group
        for d in deps:
            if d in vals and lead not in vals:
                raise InputError(f"needs {lead}", key=d)
    if "temperature_end" in vals and "temperature" not in vals:
        raise InputError("needs temperature (the start of the ramp)", key="temperature_end")
    if ("temperature_ramp_start" in vals and "temperature_ramp_end" in vals
            and vals["temperature_ramp_end"] <= vals["temperature_ramp_start"]):
        raise InputError("must be after temperature_ramp_start", key="temperature_ramp_end")
    if "pressure_step" in vals and "pressure_step_time" not in vals:
        raise InputError("needs pressure_step_time", key="pressure_step")
    if "dropout_ms" in vals:
        if vals["dropout_ms"] <= 0:
            raise InputError(f"must be positive, got {vals['dropout_ms']}", key="dropout_ms")
        if "dropout_start" not in vals:
            raise InputError("needs dropout_start", key="dropout_ms")
        per = vals.get("dropout_period", 0.0)
        if 0 < per <= vals["dropout_ms"] * 1e-3:
            raise InputError("must be longer than the dropout", key="dropout_period")
    if "spike_amplitude" in vals:
        if "spike_time" not in vals:
            raise InputError("needs spike_time", key="spike_amplitude")
        if vals.get("spike_samples", 1) < 1:
            raise InputError("must be at least 1", key="spike_samples")
    if "u_min" in vals and "u_max" in vals and not vals["u_min"] < vals["u_max"]:
        raise InputError("must be below u_max", key="u_min")
    if "width_scale" in vals and not (
            WIDTH_SCALE_RANGE[0] <= vals["width_scale"] <= WIDTH_SCALE_RANGE[1]):
        raise InputError(f"must be in [{WIDTH_SCALE_RANGE[0]:g}, "
                         f"{WIDTH_SCALE_RANGE[1]:g}], got {vals['width_scale']}", key="width_scale")


def true_edges(vals: dict, a0: float, b0: float, shift):
    """The true zone edges of a condition from the identified ones ``a0 < b0`` and the
    centre ``shift``: ``(a0 + shift, b0 + shift)``, or with ``width_scale = s`` (not 1)
    ``c + shift -+ s (b0 - a0) / 2``, ``c = (a0 + b0) / 2`` (the width scaled about the
    shifted centre)."""
    s = vals.get("width_scale", 1.0)
    if s == 1.0:
        return a0 + shift, b0 + shift
    c = 0.5 * (a0 + b0) + shift
    half = 0.5 * s * (b0 - a0)
    return c - half, c + half


def zone_shift(vals: dict, t) -> np.ndarray | float:
    """Centre shift per sample of ``t`` for a condition's values (a scalar when it is
    constant)."""
    t = np.asarray(t, dtype=float)
    shift = vals.get("offset", 0.0)
    varying = False
    if "temperature" in vals:
        t0 = vals.get("temperature_ramp_start", 0.0)
        t1 = vals.get("temperature_ramp_end", float(t[-1]) if len(t) else 0.0)
        if "temperature_end" in vals and t1 > t0:
            temp = ramp(t, vals["temperature"], vals["temperature_end"], t0, t1)
            varying = True
        elif "temperature_end" in vals:
            temp = step(t, vals["temperature"], vals["temperature_end"], t0)
            varying = True
        else:
            temp = vals["temperature"]
        shift = shift + K_T * (temp - T_REF)
    p0 = vals.get("pressure", 1.0)
    if "pressure_step" in vals:
        shift = shift + K_P * (step(t, p0, vals["pressure_step"],
                                    vals["pressure_step_time"]) - 1.0)
        varying = True
    else:
        shift = shift + K_P * (p0 - 1.0)
    if vals.get("creep_rate", 0.0) != 0.0:
        shift = shift + creep(t, vals["creep_rate"], vals.get("creep_start", 0.0))
        varying = True
    if varying:
        return np.ascontiguousarray(np.broadcast_to(shift, t.shape), dtype=float)
    return float(shift)


class ConditionInputs(NamedTuple):
    """What a condition does to one run on a time grid: the per-sample inputs and options
    of :func:`nnbc.sim.simulate.simulate` (:meth:`kwargs`) and the events it injects."""

    edges: tuple          #: true zone edges ``(a, b)``: scalars or one value per sample
    noise_std: float      #: LVDT white-noise standard deviation [position]
    u_limits: tuple | None  #: command limits ``(lo, hi)``, None for none
    hold: np.ndarray | None  #: bool per sample: sensor dropout (hold the measurement)
    extra_noise: np.ndarray | None  #: further additive disturbance per sample (spikes)
    quant: float          #: LVDT quantisation step (0: none)
    hysteresis: float     #: valve play-operator width (0: none)
    events: list          #: dicts with ``kind`` and times (``meta["events"]`` of a result)

    def kwargs(self) -> dict:
        """The keyword arguments of :func:`nnbc.sim.simulate.simulate`."""
        d = self._asdict()
        del d["events"]
        return d


def condition_inputs(vals: dict, plant, t, noise_std: float = 0.0,
                     u_limits=None) -> ConditionInputs:
    """The :class:`ConditionInputs` of a condition with values ``vals`` (checked by
    :func:`validate`) on the time grid ``t``, for ``plant`` (its identified edges are
    shifted), the scenario's ``noise_std`` and ``u_limits`` (a condition's own keys
    replace them)."""
    t = np.asarray(t, dtype=float)
    n = len(t)
    ts = plant.ts
    a, b = plant.edges
    shift = zone_shift(vals, t)
    events = []
    if "pressure_step" in vals and vals["pressure_step_time"] <= t[-1]:
        events.append({"kind": "pressure_step", "t": float(vals["pressure_step_time"]),
                       "from": float(vals.get("pressure", 1.0)),
                       "to": float(vals["pressure_step"]),
                       "shift": float(K_P * (vals["pressure_step"] - vals.get("pressure", 1.0)))})
    if "temperature_end" in vals:
        events.append({"kind": "thermal_ramp", "t_start":
                       float(vals.get("temperature_ramp_start", 0.0)),
                       "t_end": float(vals.get("temperature_ramp_end", t[-1])),
                       "from": float(vals["temperature"]), "to": float(vals["temperature_end"])})
    if vals.get("creep_rate", 0.0) != 0.0:
        events.append({"kind": "creep", "t_start": float(vals.get("creep_start", 0.0)),
                       "rate": float(vals["creep_rate"])})
    hold = None
    if "dropout_ms" in vals:
        hold, wins = dropout_mask(n, ts, vals["dropout_start"], vals["dropout_ms"],
                                  vals.get("dropout_period", 0.0))
        events += [{"kind": "dropout", "t_start": k0 * ts, "t_end": k1 * ts, "samples": k1 - k0}
                   for k0, k1 in wins]
        if not wins:
            hold = None
    extra = None
    if "spike_amplitude" in vals:
        extra, wins = spikes(n, ts, vals["spike_time"], vals["spike_amplitude"],
                             vals.get("spike_samples", 1))
        events += [{"kind": "spike", "t": k0 * ts, "samples": k1 - k0,
                    "amplitude": float(vals["spike_amplitude"])} for k0, k1 in wins]
        if not wins:
            extra = None
    lo, hi = (-math.inf, math.inf) if u_limits is None else u_limits
    lo = vals.get("u_min", lo)
    hi = vals.get("u_max", hi)
    if not lo < hi:
        raise InputError(f"must be below u_max, got {lo} >= {hi}", key="u_min")
    limits = None if (lo == -math.inf and hi == math.inf) else (lo, hi)
    hyst = float(vals.get("hysteresis", 0.0))
    if hyst > 0:
        events.append({"kind": "hysteresis", "width": hyst})
    return ConditionInputs(edges=true_edges(vals, a, b, shift),
                           noise_std=float(vals.get("noise_std", noise_std)),
                           u_limits=limits, hold=hold, extra_noise=extra,
                           quant=float(vals.get("quantization", 0.0)), hysteresis=hyst,
                           events=events)
