"""Lead design and margins, against scipy.signal and python-control."""

import control
import numpy as np
import pytest
from scipy import signal

from nnbc.kernels.lead import lead_step
from nnbc.model.lead import Lead, design_integral, design_lead, integral_tf, margins


# python-control's own margin() (the independent check) warns that it falls back to its
# FRD method for this discrete loop; the assertions below hold for either method
@pytest.mark.filterwarnings("ignore:stability_margins. Falling back:UserWarning")
def test_design_meets_specification(model):
    lead = design_lead(model, 5.0, 60.0)
    # independent check: python-control's margins of the sampled loop
    C = control.sample_system(control.tf([lead.K / lead.wz, lead.K], [1 / lead.wp, 1]),
                              model.ts, method="tustin")
    gm, pm, _, wgc = control.margin(C * model.linearize())
    assert wgc / (2 * np.pi) == pytest.approx(5.0, rel=1e-4)
    assert pm == pytest.approx(60.0, abs=1e-3)
    # the notes' rough hand design: K ~ 2.9, zero ~ 3.8 Hz, pole ~ 6.6 Hz, GM ~ 4
    assert 2.5 < lead.K < 3.5 and 3.5 < lead.fz < 4.5 and 5.5 < lead.fp < 7.0
    assert 3.5 < gm < 4.5
    m = margins(model, lead)
    assert m["closed_loop_stable"] and m["phase_margin_deg"] == pytest.approx(pm, abs=1e-3)


@pytest.mark.parametrize("fc,pm", [(2.0, 50.0), (5.0, 45.0), (8.0, 55.0)])
def test_design_other_specs(model, fc, pm):
    m = margins(model, design_lead(model, fc, pm))
    assert m["crossover_hz"] == pytest.approx(fc, rel=1e-3)
    assert m["phase_margin_deg"] == pytest.approx(pm, abs=1e-2)


def test_tustin_step_equals_cont2discrete(model, rng):
    lead = Lead(3.0, 2 * np.pi * 4.0, 2 * np.pi * 6.0)
    bd, ad, _ = signal.cont2discrete(([lead.K / lead.wz, lead.K], [1 / lead.wp, 1]),
                                     model.ts, method="bilinear")
    bd = np.ravel(bd)
    e = rng.standard_normal(500)
    expected = signal.lfilter(bd, ad, e)
    (b0, b1), (_, a1) = lead.discrete(model.ts)
    z = np.zeros(1)
    got = np.array([lead_step(b0, b1, a1, z, ek) for ek in e])
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("fc,pm", [(0.0, 60.0), (5.0, 95.0), (6000.0, 60.0), (5.0, 0.0)])
def test_impossible_specs_are_rejected(model, fc, pm):
    with pytest.raises(ValueError, match="controller"):
        design_lead(model, fc, pm)


def test_bad_explicit_lead():
    with pytest.raises(ValueError, match="controller.K"):
        Lead(-1.0, 10.0, 20.0)


def test_integral_design_keeps_45_degrees(model, lead):
    wi = design_integral(model, lead, 45.0)
    m = margins(model, lead, extra=integral_tf(wi, model.ts))
    assert m["closed_loop_stable"]
    assert 45.0 <= m["phase_margin_deg"] < 45.1
