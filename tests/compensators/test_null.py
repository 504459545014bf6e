"""nn-null (kernels/null.py, compensators/null.py, docs/null.md): the law against an
independent numpy re-implementation, boundedness under adversarial inputs, chunk
resumption, the options' errors, and honest estimates on the paper's pulse and sine."""

import math

import numpy as np
import pytest

from nnbc.compensators import Context, make_compensator
from nnbc.compensators.null import NNNull
from nnbc.errors import InputError
from nnbc.kernels.null import null_step
from nnbc.kernels.records import NULL_UNITS_MAX as NK_MAX
from nnbc.kernels.records import NUS, NUS_THETA_R
from nnbc.studies.experiments import run_case


def _ctx(scn):
    return Context(plant=scn.plant, lead=scn.lead, ts=scn.plant.ts)


class Ref:
    """docs/null.md N1-N10 written again from the equations, with named variables."""

    def __init__(self, comp, ctx):
        rv = comp.resolved(ctx)
        ts = ctx.ts
        self.c, self.half = rv["c"], rv["half"]
        self.ki = 0.5 * rv["wi"] * ts
        self.e_int, self.de_int, self.imax = comp.e_int, comp.de_int, comp.i_limit
        wc = 2 * math.pi * comp.switch_cutoff * ts
        self.af = wc / (1 + wc)
        wl = 2 * math.pi * comp.learn_cutoff * ts
        self.al = wl / (1 + wl)
        wd = 2 * math.pi * comp.de_cutoff * ts
        self.ad = wd / (1 + wd)
        self.h, self.ndw = rv["h"], max(1, round(rv["dwell"] / ts))
        self.g, self.cpl = comp.gamma * ts, comp.couple
        self.shrink, self.r0 = rv["shrink"], rv["r0"]
        self.lo, self.hi, self.wmin = -comp.span, rv["half"] + comp.span, comp.wmin
        self.nk, self.dx, self.ts = comp.nk, rv["dx"], ts
        self.th = {1: np.full(self.nk, self.half), -1: np.full(self.nk, self.half)}
        self.i = self.rprev = self.qf = self.eprev = self.def_ = 0.0
        self.side = 0
        self.kflip = 0

    def units(self, x):
        z = x / self.dx
        lam = np.maximum(0.0, 1.0 - np.abs(z - np.arange(self.nk)))
        if z >= self.nk - 1:
            lam[-1] = 1.0
        return lam

    def step(self, r, e):
        de = 0.0 if self.side == 0 else (e - self.eprev) / self.ts
        self.def_ = 0.0 if self.side == 0 else self.def_ + self.ad * (de - self.def_)
        self.eprev = e
        d = self.ki * (r + self.rprev)
        if abs(e) > self.e_int or abs(self.def_) > self.de_int:
            d = 0.0
        self.i = float(np.clip(self.i + d, -self.imax, self.imax))
        self.rprev = r
        q = r + self.i
        self.qf += self.af * (q - self.qf)
        prev = self.side
        if self.qf > self.h:
            side = 1
        elif self.qf < -self.h:
            side = -1
        else:
            side = prev if prev != 0 else (1 if self.qf >= 0 else -1)
        self.side = side
        x = max(side * q, 0.0)
        lam = self.units(x)
        u = self.c + q + side * float(lam @ self.th[side])
        if self.kflip >= self.ndw:
            dd = self.g * self.i
            self.th[side] = self.th[side] + side * dd * lam
            self.th[-side] = self.th[-side] - side * self.cpl * dd * max(0.0, 1 - x / self.dx)
            self.i -= dd
        phi_before = float(lam @ self.th[side])
        flipped = prev != 0 and prev != side
        if flipped and abs(self.qf) < self.r0 and self.kflip < self.ndw:
            self.th[prev] = self.th[prev] - self.shrink  # the whole side moves in
        w = self.th[1][0] + self.th[-1][0]
        if w < self.wmin:
            self.th[1][0] += 0.5 * (self.wmin - w)
            self.th[-1][0] += 0.5 * (self.wmin - w)
        for sd in (1, -1):
            self.th[sd] = np.clip(self.th[sd], self.lo, self.hi)
        # what the projections took from the active output returns to the integral
        self.i = float(np.clip(self.i + side * (phi_before - float(lam @ self.th[side])),
                               -self.imax, self.imax))
        self.kflip = 0 if flipped else min(self.kflip + 1, self.ndw)
        return u


def _signals(n, seed):
    rng = np.random.default_rng(seed)
    # slow wandering lead output with sign changes, small errors, a few large ones
    r = 0.03 * np.cumsum(rng.normal(0, 0.02, n)) + 0.004 * np.sin(np.arange(n) * 2e-3)
    e = r / 2.9 + rng.normal(0, 1e-4, n)
    e[n // 3:n // 3 + 50] = 0.5
    return r, e


@pytest.mark.parametrize("inverse", ["network", "two-edge"])
def test_law_matches_an_independent_numpy_implementation(scn, inverse):
    comp = NNNull(inverse=inverse, dwell=0.01, gamma=30.0)  # short dwell: learning acts
    ctx = _ctx(scn)
    p, s = comp.pack(ctx, np.random.default_rng(0))
    ref = Ref(comp, ctx)
    diag = np.zeros(2)
    r, e = _signals(20000, 1)
    moved = 0.0
    for k in range(len(r)):
        u, f = null_step(p, s, r[k], e[k], np.nan, np.nan, diag)
        assert f == 0
        assert u == pytest.approx(ref.step(r[k], e[k]), abs=1e-11), k
        assert s[NUS.integ] == pytest.approx(ref.i, abs=1e-11)
    th_r, th_l = comp.weights(p, s)
    np.testing.assert_allclose(th_r, ref.th[1], atol=1e-11)
    np.testing.assert_allclose(th_l, ref.th[-1], atol=1e-11)
    moved = np.max(np.abs(th_r - comp.resolved(ctx)["half"]))
    assert moved > 1e-3  # the run exercised the learning law


def test_step_does_not_read_the_true_edges(scn):
    comp = NNNull()
    p, s1 = comp.pack(_ctx(scn), np.random.default_rng(0))
    s2 = s1.copy()
    d = np.zeros(2)
    r, e = _signals(3000, 2)
    for k in range(len(r)):
        u1, _ = null_step(p, s1, r[k], e[k], 0.1, 0.9, d)
        u2, _ = null_step(p, s2, r[k], e[k], -5.0, np.nan, d)
        assert u1 == u2


def test_bounded_under_adversarial_inputs(scn):
    """Projection (N9) and the integral clamp (N1) hold whatever the inputs: huge,
    alternating, noisy lead outputs and errors."""
    comp = NNNull(dwell=1e-3, gamma=1e3, wmin=0.01)
    ctx = _ctx(scn)
    p, s = comp.pack(ctx, np.random.default_rng(0))
    rv = comp.resolved(ctx)
    lo, hi = -comp.span, rv["half"] + comp.span
    rng = np.random.default_rng(3)
    d = np.zeros(2)
    for k in range(40000):
        r = rng.choice([1e6, -1e6, 1e-3, -1e-3, 0.0]) * rng.random()
        e = rng.normal(0, 1e-3) if k % 7 else rng.normal(0, 1e3)
        u, f = null_step(p, s, r, e, 0.0, 0.0, d)
        assert f == 0 and math.isfinite(u)
        assert abs(s[NUS.integ]) <= comp.i_limit
        th = s[NUS_THETA_R:NUS_THETA_R + 2 * NK_MAX]
        nk = comp.nk
        assert np.all(th[:nk] >= lo - 1e-15) and np.all(th[:nk] <= hi + 1e-15)
        assert np.all(th[NK_MAX:NK_MAX + nk] >= lo - 1e-15)
        assert np.all(th[NK_MAX:NK_MAX + nk] <= hi + 1e-15)
        # the compensation beyond the demand is bounded by the weights' box (u uses the
        # integral before this sample's transfer, which moves at most gamma Ts i_limit)
        slack = comp.gamma * scn.plant.ts * comp.i_limit
        assert abs(u - (rv["c"] + r + s[NUS.integ])) <= max(abs(lo), hi) + slack + 1e-9


def test_chunked_run_is_bit_exact(scn):
    t = np.arange(30000) * scn.plant.ts
    ref = 0.1 * np.sin(2 * np.pi * 0.7 * t) + 0.05 * (t > 1.5)
    comp = make_compensator("nn-null")
    from nnbc.sim.simulate import simulate

    one = simulate(scn.plant, scn.lead, comp, ref, noise_std=1e-3, quant=1e-4)
    parts = simulate(scn.plant, scn.lead, comp, ref, noise_std=1e-3, quant=1e-4,
                     chunk=777)
    for k in ("y", "u", "diag"):
        assert np.array_equal(getattr(one, k), getattr(parts, k))
    assert np.array_equal(one.final_state.comp_state, parts.final_state.comp_state,
                          equal_nan=True)


def test_continued_run_is_bit_exact_under_a_null_shape(scn):
    """simulate(..., initial_state=first.final_state) continues nn-null on a real valve
    (condition keys) bit for bit: the weights, the integral and the monitor carry over."""
    from nnbc.sim.simulate import simulate

    t = np.arange(24000) * scn.plant.ts
    ref = 0.1 * np.sin(2 * np.pi * 0.7 * t) + 0.05 * (t > 1.2)
    cond = {"null_shape": "underlap", "side_gain_ratio": 0.7, "noise_std": 1e-3,
            "offset": 0.02}
    whole = simulate(scn.plant, scn.lead, "nn-null", ref, condition=cond, seed=4)
    first = simulate(scn.plant, scn.lead, "nn-null", ref[:10000], condition=cond, seed=4)
    rest = simulate(scn.plant, scn.lead, "nn-null", ref[10000:], condition=cond,
                    initial_state=first.final_state)
    for k in ("y", "u", "diag"):
        assert np.array_equal(getattr(whole, k),
                              np.concatenate([getattr(first, k), getattr(rest, k)])), k
    assert np.array_equal(whole.final_state.comp_state, rest.final_state.comp_state,
                          equal_nan=True)


def test_lanes_entry_points_equal_single_runs(scn):
    """The lanes front ends (simulate_lanes, simulate_sets) take nn-null: the lanes kernel
    is the NN variants' (sim.lanes.lanes_supported), so the driver runs nn-null's seeds
    one by one, each equal bit for bit to its run alone."""
    from nnbc.sim.lanes import MIN_LANES
    from nnbc.sim.simulate import simulate, simulate_lanes

    t = np.arange(6000) * scn.plant.ts
    ref = 0.2 * (t > 0.1) - 0.3 * (t > 0.4)
    comp = make_compensator("nn-null")
    seeds = list(range(MIN_LANES))
    runs = simulate_lanes(scn.plant, scn.lead, comp, ref, seeds, noise_std=1e-3)
    for s in (0, MIN_LANES - 1):
        one = simulate(scn.plant, scn.lead, comp, ref, seed=s, noise_std=1e-3)
        for k in ("y", "u", "diag"):
            assert np.array_equal(getattr(one, k), getattr(runs[s], k)), k
    assert not np.array_equal(runs[0].y, runs[1].y)  # the seeds' noise differs


@pytest.mark.parametrize("key,val", [("inverse", "mlp"), ("units", 0), ("units", 99),
                                     ("gamma", -1.0), ("couple", 1.0), ("e_int", 0.0),
                                     ("de_int", -2.0), ("h", 0.0), ("min_pm", 95.0)])
def test_bad_options_name_their_key(key, val):
    with pytest.raises(InputError) as ei:
        make_compensator("nn-null", {key: val})
    assert ei.value.key.endswith(key)


@pytest.mark.parametrize("cond", ["nominal", "bias-offset-plus", "bias-offset-minus"])
def test_identified_estimates_are_right_on_the_paper_experiments(scn, cond):
    """Honest estimates: on the paper's pulse and sine every edge flagged identified is
    within 15 % of the true width of the true edge, the null bias (reported only with
    both edges) within 10 %; an unidentified one is None."""
    a, b = scn.conditions[cond].edges(scn.plant, np.zeros(1))
    a, b = float(np.asarray(a).ravel()[-1]), float(np.asarray(b).ravel()[-1])
    w = b - a
    seen = 0
    for exp in ("pulse", "sine"):
        m = run_case(scn, cond, exp, "nn-null", 0).metrics
        for key, truth in (("edge_lower", a), ("edge_upper", b)):
            if m[key + "_identified"]:
                seen += 1
                assert abs(m[key + "_estimate"] - truth) <= 0.15 * w, (exp, key)
            else:
                assert m[key + "_estimate"] is None
        if m["null_bias_estimate"] is not None:
            assert m["edge_lower_identified"] and m["edge_upper_identified"]
            assert abs(m["null_bias_estimate"] - 0.5 * (a + b)) <= 0.10 * w
    if cond == "nominal":
        assert seen >= 1  # the pulse's rests identify an edge of the identified zone


def test_pulse_and_sine_targets(scn):
    """The issue's targets on the tuning set (these settings were chosen on it): pulse IAE
    within 2 % of nn-zone's, sine IAE below lead-integral's, no fault."""
    for cond in scn.conditions:
        zone = run_case(scn, cond, "pulse", "nn-zone", 0)
        null = run_case(scn, cond, "pulse", "nn-null", 0)
        assert null.fault == 0
        assert null.metrics["iae"] <= 1.02 * zone.metrics["iae"]
        li = run_case(scn, cond, "sine", "lead-integral", 0)
        ns = run_case(scn, cond, "sine", "nn-null", 0)
        assert ns.fault == 0 and ns.metrics["iae"] <= li.metrics["iae"]
        assert ns.metrics["tv_command"] <= 2 * li.metrics["tv_command"]
