"""The one driver (nnbc.sim.driver): noise drawn in order, compensators by name, and
runs grouped into lanes only where the lanes loop pays."""

import numpy as np
import pytest
from sim_refs import short_pulse as _ref

from nnbc.compensators.classical import LeadIntegral
from nnbc.compensators.nn import NNTracking
from nnbc.errors import InputError
from nnbc.sim.driver import as_compensator, draw_noise
from nnbc.sim.simulate import simulate_lanes


def test_noise_in_chunks_equals_one_draw():
    """The driver draws a run's noise chunk by chunk; numpy's generator gives the same
    normals in pieces as in one call, so a chunked run sees the same noise."""
    whole = draw_noise(np.random.default_rng(7), 1000, 0.3)
    rng = np.random.default_rng(7)
    parts = np.concatenate([draw_noise(rng, m, 0.3) for m in (1, 499, 500)])
    np.testing.assert_array_equal(parts, whole)
    np.testing.assert_array_equal(whole, 0.3 * np.random.default_rng(7).standard_normal(1000))
    extra = np.linspace(0, 1, 5)
    np.testing.assert_array_equal(draw_noise(np.random.default_rng(0), 5, 0.0, extra), extra)


def test_compensator_names_and_errors():
    assert isinstance(as_compensator("lead-integral"), LeadIntegral)
    assert as_compensator(None) is None
    comp = NNTracking()
    assert as_compensator(comp) is comp
    with pytest.raises(InputError, match="compensator"):
        as_compensator(3.0)
    with pytest.raises(InputError, match="no-such"):
        as_compensator("no-such")


def test_few_runs_go_one_by_one(scn, monkeypatch):
    """Below MIN_LANES runs the lanes kernel is not used (it would be slower)."""
    import nnbc.sim.driver as lanes_mod

    calls = []
    monkeypatch.setattr(lanes_mod, "Lanes", lambda *a, **k: calls.append(1) or 1 / 0)
    t, ref = _ref(0.2, scn.plant.ts)
    got = simulate_lanes(scn.plant, scn.lead, NNTracking(), ref, range(lanes_mod.MIN_LANES - 1))
    assert not calls and len(got) == lanes_mod.MIN_LANES - 1
    with pytest.raises(ZeroDivisionError):
        simulate_lanes(scn.plant, scn.lead, NNTracking(), ref, range(lanes_mod.MIN_LANES))


