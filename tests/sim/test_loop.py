"""The compiled closed loop against an independent loop built from scipy.signal.lfilter,
and its invariants: chunking, decimation, JIT-free agreement, steady-state bounds."""


import numpy as np
import pytest
from scipy import signal

from nnbc.compensators.classical import ConstantBias, LeadIntegral
from nnbc.model import plant as P
from nnbc.scenario.references import pulse, time_grid
from nnbc.sim.simulate import simulate


def independent_loop(lead, bias, ref, a, b, noise=None):
    """Sample by sample with scipy.signal.lfilter states; same ordering as the kernel
    (y[k] from past commands only, then e, r, u)."""
    bd, ad, _ = signal.cont2discrete(([lead.K / lead.wz, lead.K], [1 / lead.wp, 1]),
                                     P.TS, method="bilinear")
    bd = np.ravel(bd)
    zl = np.zeros(1)
    zp = np.zeros(4)
    x_next = 0.0  # x[k] = output of the strictly proper block before w[k]
    ys, us = [], []
    for k in range(len(ref)):
        y = np.polyval(P.OUT_POLY, x_next)
        e = ref[k] - y - (0.0 if noise is None else noise[k])
        r, zl = signal.lfilter(bd, ad, [e], zi=zl)
        u = r[0] + bias
        w = u - a if u < a else (u - b if u > b else 0.0)
        _, zp = signal.lfilter(P.LIN_NUM, P.LIN_DEN, [w], zi=zp)
        x_next = zp[0]
        ys.append(y)
        us.append(u)
    return np.array(ys), np.array(us)


def test_closed_loop_equals_independent_loop(model, lead):
    t = time_grid(0.3, P.TS)
    ref = pulse(t, 0.8, 0.01, 0.12, 0.18, 0.26)
    res = simulate(model, lead, ConstantBias(), ref)
    y, u = independent_loop(lead, P.DZ_CENTRE, ref, P.DZ_A, P.DZ_B)
    np.testing.assert_allclose(res.y, y, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res.u, u, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("comp", [ConstantBias(), LeadIntegral()])
def test_chunked_equals_single_bit_for_bit(model, lead, comp):
    t = time_grid(2.0, P.TS)
    ref = pulse(t, 1.0, 0.2, 0.8, 1.1, 1.6)
    one = simulate(model, lead, comp, ref, noise_std=1e-3, seed=3)
    many = simulate(model, lead, comp, ref, noise_std=1e-3, seed=3, chunk=3000)
    for key in ("y", "u", "r", "diag"):
        np.testing.assert_array_equal(getattr(one, key), getattr(many, key))
    assert one.metrics == many.metrics


def test_decimation_keeps_integral_metrics_exact(model, lead):
    t = time_grid(2.0, P.TS)
    ref = pulse(t, 1.0, 0.2, 0.8, 1.1, 1.6)
    full = simulate(model, lead, None, ref)
    dec = simulate(model, lead, None, ref, decim=10)
    np.testing.assert_array_equal(dec.y, full.y[::10])
    for k in ("iae", "ise", "rms_error", "max_abs_error", "rms_command", "tv_command"):
        assert dec.metrics[k] == full.metrics[k]
    # IAE from the logs, independently of the accumulator
    assert full.metrics["iae"] == pytest.approx(np.sum(np.abs(ref - full.y)) * P.TS, rel=1e-12)


@pytest.mark.parametrize("offset", [0.0, 0.05, -0.05])
def test_constant_bias_steady_state_bound(model, lead, offset):
    """With u = r + centre, the plant stops once the command is inside the true zone:
    |r| <= half width + |offset|, hence |e| <= (half width + |offset|) / K."""
    t = time_grid(8.0, P.TS)
    res = simulate(model, lead, None, pulse(t), edges=(P.DZ_A + offset, P.DZ_B + offset))
    bound = (0.0499 + abs(offset)) / lead.K
    sse = [p["sse"] for p in res.plateaus]
    assert len(sse) == 4 and max(sse) <= bound * 1.02
    # and the error is real: a dead zone the bias does not match leaves an error
    assert max(sse) > 0.1 * bound


def test_integral_action_removes_offset(model, lead):
    t = time_grid(8.0, P.TS)
    res = simulate(model, lead, LeadIntegral(), pulse(t), edges=(P.DZ_A + 0.05, P.DZ_B + 0.05))
    assert res.metrics["sse_pos"] < 1e-4


def test_same_seed_same_noise_different_seed_differs(model, lead):
    t = time_grid(0.5, P.TS)
    ref = pulse(t, 1.0, 0.1, 0.3, 0.35, 0.45)
    a = simulate(model, lead, None, ref, noise_std=1e-2, seed=1)
    b = simulate(model, lead, None, ref, noise_std=1e-2, seed=1)
    c = simulate(model, lead, None, ref, noise_std=1e-2, seed=2)
    np.testing.assert_array_equal(a.y, b.y)
    assert not np.array_equal(a.y, c.y)


@pytest.mark.parametrize("kw,match", [
    ({"edges": (0.8, 0.7)}, "a < b"),
    ({"noise_std": -1.0}, "noise_std"),
    ({"u_limits": (1.0, 0.0)}, "u_limits"),
    ({"decim": 0}, "decimate"),
])
def test_bad_simulation_arguments(model, lead, kw, match):
    with pytest.raises(ValueError, match=match):
        simulate(model, lead, None, np.zeros(100), **kw)


def test_nan_reference_names_the_time(model, lead):
    ref = np.zeros(100)
    ref[50] = np.nan
    with pytest.raises(ValueError, match="t = 0.005"):
        simulate(model, lead, None, ref)


def test_gated_integral_step_against_hand_computation(model, lead):
    """lead-integral-gated: I_k = I_{k-1} + (wi Ts / 2) g(e_k) (r_k + r_{k-1}),
    g = 1 / (1 + (e / e0)^2); with the gate off (e0 = 0) g is exactly 1."""
    from nnbc.compensators.base import Context
    from nnbc.compensators.classical import LeadIntegralGated
    from nnbc.kernels.classical import lead_integral_step

    ctx = Context(model, lead, model.ts)
    comp = LeadIntegralGated(wi=8.0, e0=0.01)
    p, s = comp.pack(ctx, np.random.default_rng(0))
    assert p[3] == 0.01 and LeadIntegral().pack(ctx, None)[0][3] == 0.0
    rng = np.random.default_rng(1)
    integ, r_prev = 0.0, 0.0
    diag = np.zeros(2)
    for _ in range(200):
        r, e = rng.standard_normal() * 0.1, rng.standard_normal() * 0.02
        integ = integ + 8.0 * model.ts / 2 / (1 + (e / 0.01) ** 2) * (r + r_prev)
        r_prev = r
        u, _ = lead_integral_step(p, s, r, e, 0.6, 0.7, diag)
        assert diag[1] == pytest.approx(integ, rel=1e-12, abs=1e-15)
        assert u == pytest.approx(r + p[0] + integ, rel=1e-12)
