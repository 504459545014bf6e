"""The compiled classical loop equals the same loop built from python-control blocks."""

import numpy as np
import pytest

from nnbc.compensators.classical import ConstantBias
from nnbc.model.pyctrl import python_control_loop
from nnbc.scenario import spec as scenario
from nnbc.sim.simulate import simulate


@pytest.fixture(scope="module")
def paper():
    return scenario.default()


def _ref(n, ts=1e-4):
    t = np.arange(n) * ts
    # a step, a sine on top: the command crosses the dead zone both ways
    return np.where(t > 0.01, 1.0, 0.0) + 0.5 * np.sin(2 * np.pi * 5 * t) - 0.3 * (t > 0.12)


@pytest.mark.parametrize("bias", [None, 0.72])
def test_compiled_loop_equals_python_control(paper, bias):
    n = 2000
    ref = _ref(n)
    b = paper.plant.null_bias if bias is None else bias
    pc = python_control_loop(paper.plant, paper.lead, b, ref)
    res = simulate(paper.plant, paper.lead, ConstantBias(bias=bias), ref)
    assert len(pc["y"]) == len(res.y) == n
    # same sample ordering: y[k] from the state before u[k], no shift
    np.testing.assert_allclose(pc["t"], res.t, rtol=0, atol=1e-12)
    for key in ("y", "r", "u"):
        np.testing.assert_allclose(pc[key], getattr(res, key), rtol=0, atol=1e-9,
                                   err_msg=key)
    # the run is not trivial: the plant moved and the command left the dead zone
    assert np.ptp(res.y) > 0.5
    a, bb = paper.plant.edges
    assert np.any(res.u > bb) and np.any(res.u < a)


def test_printed_deadzone_form():
    scn = scenario.build({"plant": {"deadzone_form": "printed"}})
    ref = _ref(1500)
    pc = python_control_loop(scn.plant, scn.lead, scn.plant.null_bias, ref)
    res = simulate(scn.plant, scn.lead, ConstantBias(), ref)
    np.testing.assert_allclose(pc["y"], res.y, rtol=0, atol=1e-9)
