"""Metrics on hand-built signals whose values are known in closed form."""

import numpy as np
import pytest

from nnbc.scenario.references import pulse, sine, time_grid
from nnbc.sim.metrics import compute_metrics, plateaus, step_metrics
from nnbc.sim.simulate import new_accumulator


def acc_of(ref, y, u, ts):
    e = ref - y
    acc = new_accumulator()
    acc[0], acc[1], acc[2] = np.abs(e).sum(), (e * e).sum(), np.abs(e).max()
    acc[3], acc[4], acc[6] = (u * u).sum(), np.abs(np.diff(u)).sum(), len(u)
    return acc


def test_plateaus_of_the_pulse():
    t = time_grid(8.0, 1e-3)
    p = plateaus(pulse(t))
    got = [(t[s], t[e - 1]) for s, e in p]
    np.testing.assert_allclose(got, [(1.0, 2.999), (3.0, 4.999), (5.0, 6.999), (7.0, 7.999)],
                               atol=1e-12)
    assert plateaus(sine(t)) == []


def test_first_order_step_response():
    """y = 1 - exp(-t/tau) after a unit step at 0.1 s: rise 10-90 % = tau ln 9,
    2 % settling = tau ln 50, no overshoot."""
    ts, tau = 1e-4, 0.05
    t = time_grid(1.0, ts)
    ref = np.where(t >= 0.1, 1.0, 0.0)
    y = np.where(t >= 0.1, 1 - np.exp(-(t - 0.1) / tau), 0.0)
    (rec,) = step_metrics(t, ref, y)
    assert rec["rise_time"] == pytest.approx(tau * np.log(9), abs=2 * ts)
    assert rec["settling_time"] == pytest.approx(tau * np.log(50), abs=2 * ts)
    assert rec["overshoot_pct"] == 0.0
    assert rec["sse"] == pytest.approx(np.mean(np.exp(-(t[-900:] - 0.1) / tau)), rel=1e-9)


def test_overshoot_and_negative_jump():
    t = time_grid(2.0, 1e-3)
    ref = np.where(t >= 1.0, -2.0, 0.0)
    y = np.where(t >= 1.0, -2.0 - 0.5 * np.exp(-(t - 1.0) / 0.1) * (t >= 1.05), 0.0)
    (rec,) = step_metrics(t, ref, y)
    assert rec["overshoot_pct"] == pytest.approx(25 * np.exp(-0.5), rel=1e-3)


def test_never_settles_is_none_not_nan():
    t = time_grid(1.0, 1e-3)
    ref = np.where(t >= 0.5, 1.0, 0.0)
    y = np.where(t >= 0.5, 0.5, 0.0)
    m, _ = compute_metrics(t, ref, y, acc_of(ref, y, y, 1e-3), 1e-3)
    assert m["settling_time"] is None and m["rise_time"] is None
    assert m["sse_mean"] == pytest.approx(0.5)


def test_integral_metrics_from_accumulator():
    ts = 1e-3
    t = time_grid(1.0, ts)
    ref = np.zeros_like(t)
    y = 0.1 * np.sin(2 * np.pi * 5 * t)
    u = np.cos(2 * np.pi * t)
    m, _ = compute_metrics(t, ref, y, acc_of(ref, y, u, ts), ts)
    assert m["iae"] == pytest.approx(0.1 * 2 / np.pi, rel=1e-3)
    assert m["ise"] == pytest.approx(0.01 / 2, rel=1e-3)
    assert m["rms_error"] == pytest.approx(0.1 / np.sqrt(2), rel=1e-3)
    assert m["rms_command"] == pytest.approx(1 / np.sqrt(2), rel=1e-3)
    assert m["tv_command"] == pytest.approx(4.0, rel=1e-3)
    assert m["sse_mean"] is None
