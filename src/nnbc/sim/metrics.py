"""Tracking metrics of one run.

Integral metrics (IAE, ISE, RMS error, max |error|, RMS command, total variation of the
command) come from running sums kept at every sample by the compiled loop, so they are
exact when logging is decimated.  Step metrics are taken on each plateau of a
piecewise-constant reference (the pulse and step references): the segment from one jump
of the reference to the next.

* steady-state error of a plateau: mean |error| over its last 10 %;
* rise time: 10 % to 90 % of the jump, first crossings after the jump;
* overshoot: largest excursion beyond the new level, in the direction of the jump, in %
  of the jump;
* 2 % settling time: time from the jump until |error| stays within 2 % of the jump.

Scalars over plateaus: ``sse_mean`` (mean over every plateau after the first jump),
``sse_pos`` / ``sse_neg`` (plateaus with positive / negative reference), ``sse_zero``;
``rise_time``, ``overshoot_pct``, ``settling_time`` are the worst (largest) over jumps.
A metric that does not apply (a sine has no plateaus, a level never reached) is ``None``.
"""

from __future__ import annotations

import numpy as np

from nnbc.kernels.loop import ACC_ABS_E, ACC_MAX_E, ACC_N, ACC_SQ_E, ACC_SQ_U, ACC_TV_U

METRIC_NAMES = ("iae", "ise", "rms_error", "max_abs_error", "sse_mean", "sse_pos", "sse_neg",
                "sse_zero", "rise_time", "overshoot_pct", "settling_time", "rms_command",
                "tv_command")

#: The compensator's final zone estimates, next to the metrics in every record
#: (:meth:`nnbc.compensators.base.Compensator.estimates`; None where it estimates nothing
#: or, for ``nn-null``, where the run did not identify the estimate).
ESTIMATE_NAMES = ("null_bias_estimate", "edge_lower_estimate", "edge_upper_estimate")

#: Whether the run contained what identifies each edge (docs/null.md, "Honest
#: estimates"): True only for a compensator that monitors it (``nn-null``) and saw it.
#: A monitoring compensator reports an unidentified estimate as None; the others
#: (``nn-zone``, ``adaptive-inverse``, the NN variants, ``lead-integral``) keep no record
#: of what their run contained, so their flags are always False and their numbers are
#: their internal parameters, not identified estimates.
IDENTIFIED_NAMES = ("edge_lower_identified", "edge_upper_identified")


def estimate_fields(comp, cp, cs) -> dict:
    """Every name of :data:`ESTIMATE_NAMES` and :data:`IDENTIFIED_NAMES` for ``comp``'s
    final state (None where it has no number; NaN, an unidentified estimate of a
    monitoring compensator, becomes None); the flags are False unless the compensator
    reports them True."""
    est = comp.estimates(cp, cs) if hasattr(comp, "estimates") else {}
    out = {}
    for k in ESTIMATE_NAMES:
        v = est.get(k)
        out[k] = float(v) if (v is not None and np.isfinite(v)) else None
    out["edge_lower_identified"] = bool(est.get("edge_lower_identified", False))
    out["edge_upper_identified"] = bool(est.get("edge_upper_identified", False))
    return out


def plateaus(ref: np.ndarray, rel_tol: float = 1e-12):
    """``(start, end)`` index pairs of the constant segments that follow a jump of ``ref``
    (``end`` exclusive).  Empty if ``ref`` is not piecewise constant (e.g. a sine)."""
    d = np.abs(np.diff(ref))
    scale = max(1.0, float(np.max(np.abs(ref)))) if len(ref) else 1.0
    jumps = np.flatnonzero(d > rel_tol * scale) + 1
    # Piecewise constant: jumps are rare (fewer than 1 % of samples).
    if len(jumps) == 0 or len(jumps) > 0.01 * len(ref):
        return []
    bounds = list(jumps) + [len(ref)]
    return [(int(bounds[i]), int(bounds[i + 1])) for i in range(len(jumps))]


def step_metrics(t, ref, y):
    """Per-plateau step metrics (list of dicts) for a piecewise-constant reference."""
    out = []
    for s, e in plateaus(ref):
        level, before = ref[s], ref[s - 1]
        jump = level - before
        err = ref[s:e] - y[s:e]
        n = e - s
        tail = max(1, n // 10)
        rec = {"t_start": float(t[s]), "t_end": float(t[e - 1]), "level": float(level),
               "jump": float(jump), "sse": float(np.mean(np.abs(err[-tail:])))}
        sgn = np.sign(jump)
        prog = (y[s:e] - before) * sgn / abs(jump)  # 0 at the old level, 1 at the new
        i10 = np.flatnonzero(prog >= 0.1)
        i90 = np.flatnonzero(prog >= 0.9)
        rec["rise_time"] = (float(t[s + i90[0]] - t[s + i10[0]])
                            if len(i10) and len(i90) else None)
        rec["overshoot_pct"] = float(max(0.0, np.max(prog) - 1.0) * 100)
        outside = np.flatnonzero(np.abs(err) > 0.02 * abs(jump))
        if len(outside) == 0:
            rec["settling_time"] = 0.0
        elif outside[-1] == n - 1:
            rec["settling_time"] = None  # still outside the band at the end of the plateau
        else:
            rec["settling_time"] = float(t[s + outside[-1] + 1] - t[s])
        out.append(rec)
    return out


def _worst(recs, key):
    vals = [r[key] for r in recs]
    if not vals:
        return None
    if any(v is None for v in vals):
        return None
    return float(max(vals))


def _mean(vals):
    return float(np.mean(vals)) if vals else None


def compute_metrics(t, ref, y, acc, ts):
    """All metrics of a run: integral ones from the accumulator, step ones from the logs."""
    n = acc[ACC_N]
    if n == 0:
        raise ValueError("metrics: empty run")
    m = {
        "iae": float(acc[ACC_ABS_E] * ts),
        "ise": float(acc[ACC_SQ_E] * ts),
        "rms_error": float(np.sqrt(acc[ACC_SQ_E] / n)),
        "max_abs_error": float(acc[ACC_MAX_E]),
        "rms_command": float(np.sqrt(acc[ACC_SQ_U] / n)),
        "tv_command": float(acc[ACC_TV_U]),
    }
    recs = step_metrics(t, ref, y)
    m["sse_mean"] = _mean([r["sse"] for r in recs])
    m["sse_pos"] = _mean([r["sse"] for r in recs if r["level"] > 0])
    m["sse_neg"] = _mean([r["sse"] for r in recs if r["level"] < 0])
    m["sse_zero"] = _mean([r["sse"] for r in recs if r["level"] == 0])
    m["rise_time"] = _worst(recs, "rise_time")
    m["overshoot_pct"] = _worst(recs, "overshoot_pct")
    m["settling_time"] = _worst(recs, "settling_time")
    return {k: m[k] for k in METRIC_NAMES}, recs
