"""nn-tracking's parameter drift on a rich reference, and the constant leakage that stops
it (docs/robustness.md, "Flight-like profile")."""

import numpy as np
import pytest

from nnbc.compensators.base import Context
from nnbc.compensators.nn import NNTrackingSigma
from nnbc.kernels.nn import layout, nn_step
from nnbc.kernels.records import nn_settings
from nnbc.scenario import spec as scenario
from nnbc.studies.robustness import flight_reference, simulate_streamed


def test_sigma_leakage_decays_weights_without_error(model, lead):
    """With zero tracking error the tracking law reduces to dWi/dt = -sigma Wi (forward
    Euler): Wi_n = Wi_0 (1 - Ts sigma)^n."""
    comp = NNTrackingSigma(sigma=0.5)
    p, s = comp.pack(Context(model, lead, model.ts), np.random.default_rng(3))
    lay = layout(comp.n1, comp.n2)
    wi0 = s[lay["Wi"]:lay["tail"]].copy()
    diag = np.zeros(2)
    n = 2000
    for _ in range(n):
        nn_step(nn_settings(p), p, s, 0.3, 0.0, diag)
    expected = wi0 * (1 - model.ts * 0.5) ** n
    np.testing.assert_allclose(s[lay["Wi"]:lay["tail"]], expected, rtol=1e-10)


@pytest.mark.parametrize("name,grows", [("nn-tracking", True), ("nn-tracking-sigma", False)])
def test_compensation_drift_on_flight_profile(name, grows):
    scn = scenario.build({"compensators": {name: {}}})
    _, ref, _ = flight_reference(300.0, scn.plant.ts)
    res = simulate_streamed(scn.plant, scn.lead, scn.compensators[name], ref, {}, seed=0,
                            decim=10)
    comp = np.abs(res.diag[:, 0])
    w = len(comp) // 3
    first, last = comp[:w].max(), comp[-w:].max()
    assert not res.diverged
    if grows:
        assert last > 1.4 * first  # measured: 1.45 -> 2.5 over 300 s
    else:
        assert last < 1.2 * first  # measured: 0.83 -> 0.86
