"""The API takes names and keyword options alike: ``simulate`` a compensator given by
its registered name, ``make_reference`` options as a dict or as keywords (as
``make_compensator``)."""

import numpy as np
import pytest

import nnbc


def test_simulate_with_a_compensator_name_equals_the_configuration(model, lead):
    t = nnbc.time_grid(0.2, model.ts)
    ref = nnbc.make_reference(t, "pulse")
    by_name = nnbc.simulate(model, lead, "nn-tracking-sigma", ref, seed=3)
    by_obj = nnbc.simulate(model, lead, nnbc.make_compensator("nn-tracking-sigma"), ref, seed=3)
    assert by_name.meta["compensator"] == "nn-tracking-sigma"
    np.testing.assert_array_equal(by_name.y, by_obj.y)
    np.testing.assert_array_equal(by_name.u, by_obj.u)


def test_simulate_with_an_unknown_name_or_type(model, lead):
    ref = np.zeros(10)
    with pytest.raises(nnbc.InputError, match="unknown compensator 'nope'"):
        nnbc.simulate(model, lead, "nope", ref)
    with pytest.raises(nnbc.InputError, match="compensator: expected a Compensator"):
        nnbc.simulate(model, lead, 3.5, ref)


def test_make_reference_keywords_equal_the_dict(model):
    t = nnbc.time_grid(2.0, model.ts)
    kw = nnbc.make_reference(t, "sine", amplitude=0.3, frequency=2.0)
    dc = nnbc.make_reference(t, "sine", {"amplitude": 0.3, "frequency": 2.0})
    np.testing.assert_array_equal(kw, dc)
    np.testing.assert_allclose(kw, 0.3 * np.sin(2 * np.pi * 2.0 * t), atol=1e-15)
    both = nnbc.make_reference(t, "sine", {"amplitude": 0.1}, amplitude=0.3, frequency=2.0)
    np.testing.assert_array_equal(both, kw)  # the keyword wins
    with pytest.raises(nnbc.InputError, match=r"reference\.amplitud"):
        nnbc.make_reference(t, "sine", amplitud=0.3)
