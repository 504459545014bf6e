"""Properties of the NN compensators and the baselines."""

from pathlib import Path

import numpy as np
import pytest
from oracles import forward_numpy

from nnbc.compensators import COMPENSATORS, make_compensator
from nnbc.compensators.base import Context
from nnbc.compensators.baselines import AdaptiveInverse
from nnbc.compensators.nn import NNPaper, NNSat
from nnbc.kernels.baselines import oracle_step
from nnbc.kernels.codes import Fault
from nnbc.kernels.nn import layout, nn_step
from nnbc.kernels.records import nn_settings
from nnbc.model.plant import paper_model
from nnbc.scenario.references import make_reference, time_grid
from nnbc.scenario.spec import DEFAULTS
from nnbc.sim.simulate import simulate

SRC = str(Path(__file__).resolve().parents[2] / "src")



def _ctx(scn):
    return Context(plant=scn.plant, lead=scn.lead, ts=scn.plant.ts)


def _packed(comp, scn, seed=3):
    p, s = comp.pack(_ctx(scn), np.random.default_rng(seed))
    return p, s, comp.init_weights(np.random.default_rng(seed))


@pytest.mark.parametrize("cls", [NNPaper, NNSat])
def test_forward_and_one_euler_step_match_numpy(scn, cls):
    comp = cls()
    p, s, w = _packed(comp, scn)
    c = scn.plant.null_bias
    r, e = 0.03, 0.01
    diag = np.zeros(2)
    u, fault = nn_step(nn_settings(p), p, s, r, e, diag)
    wnn, u_np, tau_np, sig, sig_i, E, _ = forward_numpy(comp, w, r, 0.0, 0.0, 0.0, c)
    assert fault == Fault.NONE
    assert u == pytest.approx(u_np, rel=1e-13, abs=1e-15)
    assert diag[0] == pytest.approx(c + wnn, rel=1e-13)
    assert diag[1] == pytest.approx(tau_np, rel=1e-12, abs=1e-15)
    ts = scn.plant.ts
    W_new = w["W"] + ts * (-comp.S * sig * E - comp.k1 * comp.S * w["W"])
    Wi_new = w["Wi"] + ts * (comp.T * sig_i * E - comp.k2 * comp.T * w["Wi"])
    lay = layout(comp.n1, comp.n2)
    np.testing.assert_allclose(s[lay["W"]:lay["Wi"]], W_new, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(s[lay["Wi"]:lay["tail"]], Wi_new, rtol=1e-13, atol=1e-16)


def test_sign_diagnosis_gradient_ascent_numpy():
    """tau_hat = W^T sigma: law (15) is ascent on E^2/2, E grows; tau_hat = x - W^T sigma:
    descent, E shrinks (fixed basis, fixed r)."""
    rng = np.random.default_rng(0)
    sig = np.tanh(rng.uniform(-0.3, 0.3, 20))
    W0 = rng.uniform(-1, 1, 20)
    r, x, h = 0.1, 0.1, 1e-2
    for paper in (True, False):
        W = W0.copy()
        E0 = r - (W @ sig if paper else x - W @ sig)
        for _ in range(2000):
            E = r - (W @ sig if paper else x - W @ sig)
            W = W + h * (-1.5 * sig * E)
        E1 = r - (W @ sig if paper else x - W @ sig)
        if paper:
            assert abs(E1) > 5 * abs(E0)
        else:
            assert abs(E1) < 0.2 * abs(E0)


def test_sign_diagnosis_compiled_step(scn):
    """The compiled nn-paper step at constant r, e: |E| grows; nn-sat: |E| decays."""
    out = {}
    for comp in (NNPaper(), NNSat()):
        p, s, _ = _packed(comp, scn, seed=1)
        diag = np.zeros(2)
        Es = []
        for _ in range(30000):
            nn_step(nn_settings(p), p, s, 0.02, 0.0, diag)
            Es.append(0.02 - diag[1])
        out[comp.name] = (abs(Es[100]), abs(Es[-1]))
    assert out["nn-paper"][1] > 1.5 * out["nn-paper"][0]
    assert out["nn-sat"][1] < out["nn-sat"][0]


def test_oracle_composes_to_identity_outside_band():
    a, b = 0.6447, 0.7445
    p = np.array([1e-3])
    diag = np.zeros(2)
    for r in np.r_[np.linspace(-0.5, -0.01, 50), np.linspace(0.01, 0.5, 50)]:
        oracle_step(p, np.zeros(1), r, 0.0, a, b, diag)
        assert diag[1] == pytest.approx(r, abs=1e-9)


def test_adaptive_inverse_centre_moves_to_shifted_zone(scn):
    """The centre estimate follows a +0.05 zone shift (the edge difference does not
    converge: documented limitation)."""
    t = time_grid(16.0, scn.plant.ts)
    ref = make_reference(t, "pulse", {"period": 8.0})
    a, b = scn.plant.edges
    res = simulate(scn.plant, scn.lead, AdaptiveInverse(), ref, edges=(a + 0.05, b + 0.05))
    ah, bh = res.final_state.comp_state
    assert abs(0.5 * (ah + bh) - (0.5 * (a + b) + 0.05)) < 0.02
    assert ah < bh


@pytest.mark.parametrize("name", sorted(COMPENSATORS))
def test_chunked_equals_single(scn, name):
    comp = make_compensator(name)
    t = time_grid(1.5, scn.plant.ts)
    ref = make_reference(t, "pulse", {"pos_start": 0.2, "pos_end": 0.7, "neg_start": 0.9,
                                      "neg_end": 1.3})
    a, b = scn.plant.edges
    one = simulate(scn.plant, scn.lead, comp, ref, edges=(a + 0.05, b + 0.05), seed=4)
    many = simulate(scn.plant, scn.lead, comp, ref, edges=(a + 0.05, b + 0.05), seed=4,
                    chunk=1000)
    assert np.array_equal(one.u, many.u) and np.array_equal(one.diag, many.diag)
    assert np.array_equal(one.final_state.comp_state, many.final_state.comp_state)


def test_seeds_fix_the_weights(scn):
    comp = NNPaper()
    p1, s1 = comp.pack(_ctx(scn), np.random.default_rng(7))
    p2, s2 = comp.pack(_ctx(scn), np.random.default_rng(7))
    p3, s3 = comp.pack(_ctx(scn), np.random.default_rng(8))
    assert np.array_equal(p1, p2) and np.array_equal(s1, s2)
    assert not np.array_equal(p1, p3) and not np.array_equal(s1, s3)
    w = comp.init_weights(np.random.default_rng(7))
    assert np.all(np.abs(w["V"]) <= 0.1) and np.all(np.abs(w["v0"]) <= 0.2)
    assert np.all(np.abs(w["W"]) <= 1.0) and np.all(np.abs(w["Wi"]) <= 0.1)
    assert w["W"].shape == (20,) and w["Wi"].shape == (24,) and w["Vi"].shape == (2, 24)


def test_divergence_guard_trips_with_cause_and_time(scn):
    t = time_grid(2.0, scn.plant.ts)
    ref = make_reference(t, "pulse", {"pos_start": 0.2, "pos_end": 1.0, "neg_start": 1.2,
                                      "neg_end": 1.8})
    res = simulate(scn.plant, scn.lead, NNPaper(S=1e5, T=1e5), ref)
    assert res.diverged and res.fault == Fault.WEIGHTS
    assert res.cause == "weight norm beyond bound"
    assert 0 < res.fault_time < 2.0
    assert np.all(np.isfinite(res.u)) and len(res.u) == len(res.t)
    rec = res.record()
    assert rec["diverged"] and rec["fault_time"] == res.fault_time


def test_options_validated():
    with pytest.raises(ValueError, match="nn-paper.S"):
        make_compensator("nn-paper", {"S": "big"})
    with pytest.raises(ValueError, match="unknown option"):
        make_compensator("nn-tracking", {"Sx": 1.0})
    with pytest.raises(ValueError, match="nn1_input"):
        make_compensator("nn-sat", {"nn1_input": "other"})
    assert make_compensator("nn-paper", {"self_ref": False}).self_ref is False


def test_defaults_list_every_compensator():
    assert set(DEFAULTS["compensators"]) == set(COMPENSATORS)


def test_paper_model_bias():
    assert paper_model().null_bias == pytest.approx(0.6946, abs=1e-4)
