"""The numpy replicas of nnbc._lti against the scipy / python-control functions they
replace on the run path: equal bit for bit (compared as bytes, so that even the sign of a
zero counts), on the default scenario and on random parameter sets."""

import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy import optimize, signal

from nnbc.model import _lti
from nnbc.model.lead import Lead, design_integral, design_lead, integral_tf, loop_check, margins
from nnbc.model.plant import HWModel, paper_model


def same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def random_leads(n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        K = 10 ** rng.uniform(-2, 2)
        wz = 10 ** rng.uniform(-1, 3)
        wp = wz * 10 ** rng.uniform(-1, 1.5)
        yield Lead(K, wz, wp), 10 ** rng.uniform(-5, -2)


def test_tustin_equals_bilinear(lead, model):
    cases = [(lead, model.ts)] + list(random_leads(300))
    for ld, ts in cases:
        b, a = ld.continuous()
        ref = signal.bilinear(b, a, fs=1.0 / ts)
        got = _lti.tustin1(b, a, ts)
        assert got is not None and same(got[0], ref[0]) and same(got[1], ref[1])
    rng = np.random.default_rng(1)
    for wi in 10 ** rng.uniform(-3, 4, 200):  # the integral term (1 + wi/s)
        ts = 10 ** rng.uniform(-5, -2)
        ref = signal.bilinear([1.0, wi], [1.0, 0.0], fs=1.0 / ts)
        got = _lti.tustin1([1.0, wi], [1.0, 0.0], ts)
        assert same(got[0], ref[0]) and same(got[1], ref[1])
    assert _lti.tustin1([1.0, 2.0, 3.0], [1.0, 1.0], 1e-4) is None  # not first order


def _reference_check(plant, lead, x0=0.0, wi=None):
    m = margins(plant, lead, x0, extra=None if wi is None else integral_tf(wi, plant.ts))
    return {k: m[k] for k in ("phase_margin_deg", "crossover_hz", "closed_loop_stable",
                              "max_pole_radius")}


def _check_equal(plant, ld, wi=None):
    got = loop_check(plant, ld, wi=wi)
    ref = _reference_check(plant, ld, wi=wi)
    assert got.keys() == ref.keys()
    for k in got:
        assert same(got[k], ref[k]), (k, got[k], ref[k])


def test_loop_check_equals_python_control_default(model, lead):
    for wi in (None, 0.5, 5.0, 27.0, 80.0, 200.0):
        _check_equal(model, lead, wi)


def _likely_frd(plant, ld, wi=None):
    from control.margins import _likely_numerical_inaccuracy

    L = ld.tf(plant.ts) * plant.linearize()
    if wi is not None:
        L = L * integral_tf(wi, plant.ts)
    return bool(_likely_numerical_inaccuracy(L))


def test_loop_check_equals_python_control_random():
    """Random leads on the paper plant (python-control's FRD fallback) and on random
    second-order plants (its polynomial method): both paths of stability_margins."""
    rng = np.random.default_rng(3)
    pm = paper_model()
    paths = set()
    for i in range(60):
        ld = Lead(10 ** rng.uniform(-0.5, 1), 2 * np.pi * 10 ** rng.uniform(0, 1.3),
                  2 * np.pi * 10 ** rng.uniform(0.3, 1.7))
        if i % 2:
            r1, r2 = rng.uniform(0.3, 0.99, 2)
            plant = HWModel(ts=1e-3, num=(0.0, rng.uniform(0.01, 0.5), rng.uniform(-0.2, 0.2)),
                            den=(1.0, -(r1 + r2), r1 * r2), output_nl="none", output_params=())
        else:
            plant = pm
        wi = None if i % 3 == 0 else float(10 ** rng.uniform(-1, 2.5))
        paths.add(_likely_frd(plant, ld, wi))
        _check_equal(plant, ld, wi)
    assert paths == {True, False}


def _design_lead_reference(plant, fc=5.0, pm=60.0):
    """nnbc's design_lead as it was, with scipy.signal.bilinear and scipy's brentq."""
    from nnbc.model.lead import _freq

    ts = plant.ts
    wc = 2 * np.pi * fc
    num = np.asarray(plant.pack().num) * plant.output_slope(0.0)
    den = np.asarray(plant.pack().den)
    p = _freq(num, den, wc, ts)
    phi = np.radians(pm) - np.pi - np.angle(p)
    phi = (phi + np.pi) % (2 * np.pi) - np.pi

    def disc(ld):
        b, a = ld.continuous()
        bd, ad = signal.bilinear(b, a, fs=1.0 / ts)
        return bd / ad[0], ad / ad[0]

    def lead_of(alpha):
        s = np.sqrt(alpha)
        return Lead(1.0, wc / s, wc * s)

    def phase_err(alpha):
        bd, ad = disc(lead_of(alpha))
        return np.angle(_freq(bd, ad, wc, ts)) - phi

    alpha = optimize.brentq(phase_err, 1e-4, 1e4, xtol=1e-14)
    base = lead_of(alpha)
    bd, ad = disc(base)
    K = 1.0 / abs(_freq(bd, ad, wc, ts) * p)
    return Lead(float(K), float(base.wz), float(base.wp))


def _design_integral_reference(plant, lead, min_pm=45.0):
    """nnbc's design_integral as it was: python-control's margins, scipy's brentq."""
    def pm_of(wi):
        m = margins(plant, lead, 0.0, extra=integral_tf(wi, plant.ts))
        return m["phase_margin_deg"] if m["closed_loop_stable"] else -1.0

    wc = 2 * np.pi * margins(plant, lead)["crossover_hz"]
    lo, hi = 1e-3 * wc, wc
    if pm_of(hi) >= min_pm:
        return float(hi)
    x = optimize.brentq(lambda lw: pm_of(np.exp(lw)) - min_pm, np.log(lo), np.log(hi),
                        xtol=1e-6)
    wi = float(np.exp(x))
    while pm_of(wi) < min_pm:
        wi *= 1 - 1e-6
    return wi


@pytest.mark.parametrize("fc,pm", [(5.0, 60.0), (2.0, 50.0), (3.3, 65.0), (8.0, 55.0)])
def test_designs_equal_scipy_python_control(model, fc, pm):
    lead = design_lead(model, fc, pm)
    assert lead == _design_lead_reference(model, fc, pm)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for min_pm in (30.0, 45.0):
            assert same(design_integral(model, lead, min_pm),
                        _design_integral_reference(model, lead, min_pm))


def test_run_path_does_not_import_scipy_signal_or_control():
    """Building the default scenario and running a loop loads neither scipy.signal nor
    python-control (nor matplotlib, which python-control imports)."""
    code = ("import sys, numpy as np\n"
            "from nnbc.scenario import spec as scenario\nfrom nnbc.sim.simulate import run_long\n"
            "scn = scenario.default()\n"
            "for name in ('lead-integral', 'nn-tracking'):\n"
            "    run_long(scn.plant, scn.lead, scn.compensators[name], np.sin, 2000, decim=100)\n"
            "mods = ('control', 'matplotlib', 'scipy.signal')\n"
            "print(sorted(m for m in mods if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_fallback_to_python_control(model, lead):
    """Where python-control takes a path not repeated (here a zero numerator: an output
    map with zero slope), loop_check uses margins itself."""
    flat = HWModel(output_nl="none", output_params=(), num=(0.0, 0.0), den=(1.0, -0.5))
    with pytest.raises(Exception) as ref:
        _reference_check(flat, lead)
    with pytest.raises(type(ref.value)):
        loop_check(flat, lead)
