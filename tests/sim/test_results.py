"""Results (nnbc.sim.results): saved and loaded whole, a list type with a table view,
fault causes as codes."""

import math

import numpy as np
import pytest

from nnbc.kernels.codes import Fault
from nnbc.model import plant as P
from nnbc.model.lead import design_lead
from nnbc.scenario.references import pulse, time_grid
from nnbc.sim.results import SimResult, SimResults, clean_value
from nnbc.sim.simulate import simulate


@pytest.fixture(scope="module")
def model():
    return P.paper_model()


@pytest.fixture(scope="module")
def lead(model):
    return design_lead(model, fc=5.0, pm=60.0)


def test_result_save_load(tmp_path, model, lead):
    t = time_grid(0.5, P.TS)
    res = simulate(model, lead, None, pulse(t, 1.0, 0.1, 0.3, 0.35, 0.45), meta={"x": 1})
    res.save(tmp_path / "r.npz")
    back = type(res).load(tmp_path / "r.npz")
    np.testing.assert_array_equal(back.u, res.u)
    assert back.metrics == res.metrics and back.meta == res.meta


def test_result_list_table(model, lead):
    t = time_grid(0.3, P.TS)
    ref = pulse(t, 1.0, 0.1, 0.3, 0.35, 0.45)
    runs = SimResults(simulate(model, lead, None, k * ref, meta={"k": k}) for k in (0.5, 1.0))
    table = runs.to_pandas()
    assert list(table["k"]) == [0.5, 1.0]
    assert list(table["iae"]) == [r.metrics["iae"] for r in runs]
    assert runs.records() == [r.record() for r in runs]
    assert isinstance(runs[0], SimResult) and len(runs) == 2


def test_fault_cause_and_clean_values():
    empty = np.empty(0)
    res = SimResult(t=empty, ref=empty, y=empty, r=empty, u=empty, diag=np.empty((0, 2)),
                    fault=int(Fault.WEIGHTS))
    assert res.diverged and res.fault_cause is Fault.WEIGHTS
    assert clean_value(np.float64(math.inf)) is None
    assert clean_value(np.int64(3)) == 3 and type(clean_value(np.int64(3))) is int
    assert clean_value(np.bool_(True)) is True
