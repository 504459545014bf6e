"""The plant against independent computations: scipy.signal.lfilter, numpy.roots."""

import numpy as np
import pytest
from scipy import signal

from nnbc.model import plant as P


def reference_deadzone(u, a, b, form="continuous"):
    u = np.asarray(u, float)
    inside = (u >= a) & (u <= b)
    if form == "continuous":
        return np.where(u < a, u - a, np.where(u > b, u - b, 0.0))
    return np.where(inside, 0.0, u)


@pytest.mark.parametrize("form", ["continuous", "printed"])
def test_open_loop_random_equals_lfilter(form, rng):
    m = P.paper_model(form)
    u = rng.uniform(0.0, 1.4, 6000)
    y, x, w, _ = P.simulate_open_loop(m, u)
    w_ref = reference_deadzone(u, P.DZ_A, P.DZ_B, form)
    x_ref = signal.lfilter(P.LIN_NUM, P.LIN_DEN, w_ref)
    y_ref = np.polyval(P.OUT_POLY, x_ref)
    np.testing.assert_array_equal(w, w_ref)
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12 * max(1, np.abs(x_ref).max()))
    np.testing.assert_allclose(y, y_ref, rtol=1e-12, atol=1e-12)


def test_open_loop_step_equals_lfilter(model):
    u = np.where(np.arange(3000) >= 100, 0.9, 0.6946)
    y, x, _, _ = P.simulate_open_loop(model, u)
    x_ref = signal.lfilter(P.LIN_NUM, P.LIN_DEN, reference_deadzone(u, P.DZ_A, P.DZ_B))
    np.testing.assert_allclose(y, np.polyval(P.OUT_POLY, x_ref), rtol=1e-12, atol=1e-12)
    # Inside the zone nothing moves; three samples of delay after the step.
    assert np.all(x[:103] == 0.0) and x[103] != 0.0


def test_time_varying_edges_and_resume(model, rng):
    n = 4000
    u = rng.uniform(0.5, 0.9, n)
    a = P.DZ_A + 0.05 * np.sin(np.arange(n) / 300)
    b = a + 0.0998
    y, _, w, zf = P.simulate_open_loop(model, u, a, b)
    np.testing.assert_array_equal(w, np.where(u < a, u - a, np.where(u > b, u - b, 0.0)))
    y1, _, _, z1 = P.simulate_open_loop(model, u[:1500], a[:1500], b[:1500])
    y2, _, _, z2 = P.simulate_open_loop(model, u[1500:], a[1500:], b[1500:], zi=z1)
    np.testing.assert_array_equal(np.concatenate([y1, y2]), y)
    np.testing.assert_array_equal(z2, zf)


def test_poles_zero_and_turning_point(model):
    poles = np.sort_complex(model.poles())
    # numpy.roots of the denominator, independently of the model's own code
    expected = np.sort_complex(np.r_[np.roots(P.LIN_DEN), 0.0])
    np.testing.assert_allclose(poles, expected, atol=1e-12)
    assert np.any(np.abs(poles - 1.0) < 1e-9), "integrator pole at z = 1"
    np.testing.assert_allclose(sorted(poles.real)[1:], [-0.98385, 0.0, 0.99425, 1.0][1:],
                               atol=5e-5)
    np.testing.assert_allclose(model.zeros(), [1.01482], atol=5e-5)
    np.testing.assert_allclose(model.output_turning_point(), -1.90, atol=0.01)
    assert model.null_bias == pytest.approx(0.6946)


def test_frequency_response_matches_notes(model):
    Pl = model.linearize()
    for f, mag, ph in ((2, 0.70, -107), (5, 0.26, -131), (10, 0.105, -161)):
        h = complex(Pl(np.exp(1j * 2 * np.pi * f * model.ts)))
        assert abs(h) == pytest.approx(mag, rel=0.03)
        assert np.degrees(np.angle(h)) == pytest.approx(ph, abs=1.0)


@pytest.mark.parametrize("kw,field", [
    ({"input_params": (0.8, 0.7)}, "input_params"),
    ({"ts": 0.0}, "ts"),
    ({"ts": float("nan")}, "ts"),
    ({"input_nl": "bogus"}, "input_nl"),
    ({"den": (0.0, 1.0)}, "den"),
    ({"num": (0.0, float("inf"))}, "num"),
])
def test_bad_models_name_the_field(kw, field):
    with pytest.raises(ValueError, match=f"plant.{field}"):
        P.HWModel(**kw)


def test_non_finite_command_is_rejected(model):
    with pytest.raises(ValueError, match="sample 3"):
        P.simulate_open_loop(model, [0.7, 0.7, 0.7, np.nan])


def test_model_file_round_trip(tmp_path, model):
    path = tmp_path / "m.toml"
    P.save_model(model, path, extra={"fit": {"fit_pct": 90.0}})
    assert P.load_model(path) == model
    path.write_text("[model]\nts = 1e-4\nbogus = 1\n")
    with pytest.raises(ValueError, match="model.bogus"):
        P.load_model(path)
