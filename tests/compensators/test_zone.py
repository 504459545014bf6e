"""nn-zone (kernels/zone.py, compensators/zone.py), the zone estimates in every record,
the width_scale condition, the held-out reference kinds and the divergence-check fix."""

import math

import numpy as np
import pytest
from scipy import signal as sps

from nnbc.compensators import Context, make_compensator
from nnbc.kernels import zone as kz
from nnbc.model import environment as env
from nnbc.scenario.references import make_reference, time_grid
from nnbc.sim.metrics import ESTIMATE_NAMES
from nnbc.sim.simulate import simulate


# ------------------------------------------------------------------ stage functions
def _fixed_points(r, h, delta):
    """Stable fixed points of rho = tanh((r + h rho)/delta), by bisection on a grid."""
    x = np.linspace(-1, 1, 20001)
    f = np.tanh((r + h * x) / delta) - x
    roots = x[:-1][np.sign(f[:-1]) != np.sign(f[1:])]
    # stable: slope of the map below 1
    return [x0 for x0 in roots if h / delta * (1 - np.tanh((r + h * x0) / delta) ** 2) < 1]


def test_direction_neuron_is_bistable_with_hysteresis():
    h, delta = 0.005, 0.00125
    # inside the band there are two stable states (memory), outside only one
    assert len(_fixed_points(0.0, h, delta)) == 2
    assert len(_fixed_points(0.9 * h, h, delta)) == 1
    # iterating the compiled unit: from -1 it stays -1 up to about +h, then flips
    rho = -1.0
    flips = None
    for r in np.linspace(-0.01, 0.01, 4001):
        new = kz.direction_neuron_z2.py_func(r, rho, h, delta)
        if rho < 0 < new and flips is None:
            flips = r
        rho = new
    assert flips is not None and 0.5 * h < flips < h
    # and back: from +1 it flips only below about -h/2
    back = None
    for r in np.linspace(0.01, -0.01, 4001):
        new = kz.direction_neuron_z2.py_func(r, rho, h, delta)
        if rho > 0 > new and back is None:
            back = r
        rho = new
    assert back is not None and -h < back < -0.5 * h


def test_output_units_have_disjoint_support_when_saturated():
    w, sr, sl = kz.output_layer_z3.py_func(1.0, 0.6, 0.8)
    assert (sr, sl, w) == (1.0, 0.0, 0.8)
    w, sr, sl = kz.output_layer_z3.py_func(-1.0, 0.6, 0.8)
    assert (sr, sl, w) == (0.0, 1.0, 0.6)
    # a learning step scaled by sigma_L leaves b_hat exactly unchanged at rho = -1
    er = 0.01
    assert 0.8 + 1e-3 * sr * er == 0.8


def test_projection_lands_in_the_convex_set_and_is_idempotent(rng):
    lo, hi, wmin = 0.3, 1.1, 0.05
    for _ in range(2000):
        a, b = rng.uniform(-1, 2, 2)
        pa, pb = kz.projection_z6.py_func(a, b, lo, hi, wmin)
        assert lo - 1e-12 <= pa and pb <= hi + 1e-12 and pb - pa >= wmin - 1e-12
        assert kz.projection_z6.py_func(pa, pb, lo, hi, wmin) == pytest.approx((pa, pb))
        if lo <= a and b <= hi and b - a >= wmin:
            assert (pa, pb) == (a, b)  # no change inside the set


def test_rest_law_signs():
    # at rest, r > 0 raises only b_hat, r < 0 lowers only a_hat; nothing while moving
    er, el = kz.rest_law_z5.py_func(0.01, 0.05, True)
    assert er > 0 and el == 0
    er, el = kz.rest_law_z5.py_func(-0.01, 0.05, True)
    assert er == 0 and el < 0
    assert kz.rest_law_z5.py_func(0.01, 0.05, False) == (0.0, 0.0)
    # the near-rest gate: 1/(1 + (r/r0)^2)
    assert kz.rest_law_z5.py_func(0.05, 0.05, True)[0] == pytest.approx(0.05 / 2)


def test_step_does_not_read_the_true_edges(scn, rng):
    comp = make_compensator("nn-zone")
    ctx = Context(scn.plant, scn.lead, scn.plant.ts)
    p, s0 = comp.pack(ctx, np.random.default_rng(0))
    s1, s2 = s0.copy(), s0.copy()
    d = np.zeros(2)
    for _ in range(3000):
        r, e = rng.normal(0, 0.02, 2)
        u1, f1 = kz.zone_step(p, s1, r, e, 0.0, 1.0, d)
        u2, f2 = kz.zone_step(p, s2, r, e, -5.0, 7.0, d)
        assert u1 == u2 and f1 == f2 == 0
    assert np.array_equal(s1, s2)


# ------------------------------------------------------------- closed-loop properties
def test_learns_the_true_edges_on_the_pulse(scn):
    t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
    res = simulate(scn.plant, scn.lead, make_compensator("nn-zone"), ref)
    a, b = scn.plant.edges
    assert res.metrics["edge_lower_estimate"] == pytest.approx(a, abs=0.1 * (b - a))
    assert res.metrics["edge_upper_estimate"] == pytest.approx(b, abs=0.1 * (b - a))
    # and beats constant bias by far on the plateaus
    base = simulate(scn.plant, scn.lead, make_compensator("constant-bias"), ref)
    assert res.metrics["sse_mean"] < base.metrics["sse_mean"] / 8


def test_estimates_stay_in_the_projection_set_under_a_far_zone(scn):
    """Boundedness by projection: a true zone far outside the projection range cannot
    push the estimates out of it, and the run stays finite."""
    comp = make_compensator("nn-zone", {"span": 0.05})
    t = time_grid(6.0, scn.plant.ts)
    ref = make_reference(t, "staircase", {"seed": 3})
    a0, b0 = scn.plant.edges
    res = simulate(scn.plant, scn.lead, comp, ref, edges=(a0 + 0.4, b0 + 0.4), noise_std=1e-3)
    assert not res.diverged
    assert a0 - 0.05 - 1e-12 <= res.metrics["edge_lower_estimate"]
    assert res.metrics["edge_upper_estimate"] <= b0 + 0.05 + 1e-12
    assert np.all(np.isfinite(res.u))


def test_every_record_has_the_estimate_fields(scn):
    from nnbc.report.tables import RECORD_KEYS, records

    i = RECORD_KEYS.index("tv_command")
    assert RECORD_KEYS[i + 1:i + 4] == ESTIMATE_NAMES
    ref = np.zeros(2000)
    out = {}
    for name in ("constant-bias", "lead-integral", "adaptive-inverse", "nn-tracking",
                 "nn-zone", "oracle-inverse"):
        res = simulate(scn.plant, scn.lead, make_compensator(name), ref)
        rec = records([res])[0]
        assert all(k in rec for k in ESTIMATE_NAMES)
        out[name] = rec
    assert all(out["constant-bias"][k] is None for k in ESTIMATE_NAMES)
    assert all(out["oracle-inverse"][k] is None for k in ESTIMATE_NAMES)
    assert out["lead-integral"]["edge_lower_estimate"] is None
    for name in ("adaptive-inverse", "nn-zone", "nn-tracking"):
        r = out[name]
        assert r["null_bias_estimate"] == pytest.approx(
            0.5 * (r["edge_lower_estimate"] + r["edge_upper_estimate"]))


def test_nn_estimate_is_the_network_evaluated_at_rest(scn):
    """The NN variants' edge estimate is NN2's output at w_n = +-1, de/dt = 0: compare with
    the module's independent numpy forward pass."""
    from oracles import forward_numpy

    comp = make_compensator("nn-tracking")
    ctx = Context(scn.plant, scn.lead, scn.plant.ts)
    wts = comp.init_weights(np.random.default_rng(7))
    p, s = comp.pack(ctx, np.random.default_rng(7))
    est = comp.estimates(p, s)
    c = comp.bias_value(ctx)
    # forward_numpy with a large positive / negative first input and de/dt = 0
    up = forward_numpy(comp, wts, 1e9, 0.0, 0.0, 1.0, c)[0]
    lo = forward_numpy(comp, wts, -1e9, 0.0, 0.0, 1.0, c)[0]
    assert est["edge_upper_estimate"] == pytest.approx(c + up, abs=1e-6)
    assert est["edge_lower_estimate"] == pytest.approx(c + lo, abs=1e-6)


# --------------------------------------------------------------------- width_scale
def test_width_scale_scales_about_the_shifted_centre(scn):
    t = np.arange(10) * scn.plant.ts
    a0, b0 = scn.plant.edges
    kw = env.condition_inputs({"offset": 0.03, "width_scale": 1.5}, scn.plant, t).kwargs()
    a, b = kw["edges"]
    assert 0.5 * (a + b) == pytest.approx(0.5 * (a0 + b0) + 0.03)
    assert b - a == pytest.approx(1.5 * (b0 - a0))
    kw1 = env.condition_inputs({"offset": 0.03, "width_scale": 1.0}, scn.plant, t).kwargs()
    assert kw1["edges"] == (a0 + 0.03, b0 + 0.03)  # 1: bit for bit the old edges


@pytest.mark.parametrize("bad", [0.0, -1.0, 20.0])
def test_width_scale_rejected(bad, tmp_path):
    from nnbc.scenario.spec import ScenarioError, load

    with pytest.raises(ValueError, match="width_scale"):
        env.validate({"width_scale": bad})
    f = tmp_path / "w.toml"
    f.write_text(f"[conditions.c]\nwidth_scale = {bad}\n")
    with pytest.raises(ScenarioError, match=r"w\.toml.*width_scale"):
        load(f)


# ------------------------------------------------------------------ reference kinds
def test_staircase_is_seeded_and_in_range():
    t = time_grid(40.0, 1e-3)
    opts = {"level_min": -0.5, "level_max": 0.7, "hold_min": 1.0, "hold_max": 3.0,
            "seed": 11}
    x = make_reference(t, "staircase", opts)
    assert np.array_equal(x, make_reference(t, "staircase", opts))
    assert not np.array_equal(x, make_reference(t, "staircase", dict(opts, seed=12)))
    jumps = np.flatnonzero(np.diff(x) != 0) + 1
    holds = np.diff(jumps) * 1e-3
    assert np.all(holds >= 1.0 - 1e-9) and np.all(holds <= 3.0 + 1e-9)
    lv = x[jumps]
    assert lv.min() >= -0.5 and lv.max() <= 0.7
    assert np.all(np.abs(np.diff(x[np.r_[0, jumps]])) >= 0.05 - 1e-12)


def test_multisine_peak_and_lines():
    ts = 1e-3
    t = time_grid(100.0, ts)
    x = make_reference(t, "multisine", {"amplitude": 0.5, "f_min": 0.1, "f_max": 2.0,
                                        "components": 4, "seed": 5})
    assert np.max(np.abs(x)) == pytest.approx(0.5)
    f, pxx = sps.periodogram(x, fs=1 / ts)
    top = np.sort(f[np.argsort(pxx)[-4:]])
    assert top == pytest.approx(np.geomspace(0.1, 2.0, 4), abs=0.011)


def test_triangle_slopes():
    t = time_grid(20.0, 1e-3)
    x = make_reference(t, "triangle", {"amplitude": 0.25, "frequency": 0.1, "phase_deg": 90})
    assert x[0] == pytest.approx(0.0, abs=1e-12)
    assert np.max(x) == pytest.approx(0.25, abs=1e-3) and np.min(x) == pytest.approx(-0.25,
                                                                                    abs=1e-3)
    slopes = np.diff(x) / 1e-3
    interior = np.abs(np.diff(slopes)) < 1e-6
    assert np.allclose(np.abs(slopes[1:][interior]), 4 * 0.25 * 0.1, rtol=1e-6)


def test_flight_kind_is_the_robustness_profile():
    from nnbc.studies.robustness import flight_reference

    t, ref, _ = flight_reference(30.0, 1e-4)
    x = make_reference(time_grid(30.0, 1e-4), "flight", {})
    assert np.array_equal(x, ref)


# ---------------------------------------------------------------- divergence check
def test_divergence_check_applies_the_whole_condition(scn):
    """The check used to apply only the zone edges of a condition; now its noise too:
    its run equals a direct simulate() with every input of the condition."""
    import dataclasses

    from nnbc.report.nn import long_summary
    from nnbc.scenario.conditions import Condition
    from nnbc.studies.divergence import long_check, pulse_train

    conds = {"noisy": Condition("noisy", offset=0.02, noise_std=2e-3),
             "quiet": Condition("quiet", offset=0.02)}
    s2 = dataclasses.replace(scn, conditions=conds, seeds=1,
                             compensators={"nn-tracking": make_compensator("nn-tracking")})
    done = long_check(s2, seeds=1, duration=2.0,
                      plan=[("nn-tracking", "noisy"), ("nn-tracking", "quiet")])
    _, recs = long_summary(done[0], done[1], 2.0, done[2], done[3])
    t, ref = pulse_train(2.0, scn.plant.ts)
    for rec, cond_name in zip(recs, ("noisy", "quiet"), strict=True):
        kw = conds[cond_name].inputs(scn.plant, t).kwargs()
        direct = simulate(scn.plant, scn.lead, make_compensator("nn-tracking"), ref, seed=0,
                          decim=50, **kw)
        assert rec["iae"] == direct.metrics["iae"]
    assert recs[0]["iae"] != recs[1]["iae"]
    assert math.isfinite(recs[0]["iae"])


def test_streamed_run_scales_the_width_like_condition_inputs(scn):
    """The streamed driver (robustness flights) builds the true edges chunk by chunk with
    the same width scaling as condition_inputs: the same run bit for bit."""
    from nnbc.studies.robustness import simulate_streamed

    vals = {"offset": -0.03, "width_scale": 0.6, "noise_std": 1e-3}
    t = time_grid(1.0, scn.plant.ts)
    ref = make_reference(t, "staircase", {"hold_min": 0.2, "hold_max": 0.3, "seed": 2})
    comp = make_compensator("nn-zone")
    a = simulate_streamed(scn.plant, scn.lead, comp, ref, vals, seed=3, chunk=3000)
    kw = env.condition_inputs(vals, scn.plant, t).kwargs()
    b = simulate(scn.plant, scn.lead, comp, ref, seed=3, **kw)
    assert np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u)
    assert a.metrics == b.metrics
