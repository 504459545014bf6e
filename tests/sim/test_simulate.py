"""The simulate front end: conditions given as a mapping, runs continued from a result's
final state, compensators given by name."""

import numpy as np
import pytest

import nnbc
from nnbc.errors import InputError
from nnbc.scenario import spec
from nnbc.scenario.conditions import Condition
from nnbc.sim.results import RunState

#: A condition that moves everything a continuation must carry on: noise (the noise
#: stream), a creeping null (time-varying edges), quantisation and valve hysteresis.
COND = {"offset": 0.03, "noise_std": 1e-3, "creep_rate": 0.01, "quantization": 1e-4,
        "hysteresis": 0.01}


@pytest.fixture(scope="module")
def loop():
    model = nnbc.paper_model()
    lead = nnbc.design_lead(model, fc=5.0, pm=60.0)
    t = nnbc.time_grid(2.0, model.ts)
    ref = nnbc.make_reference(t, "pulse", {"pos_start": 0.2, "pos_end": 0.9,
                                           "neg_start": 1.1, "neg_end": 1.7})
    return model, lead, ref


@pytest.mark.parametrize("name", ["nn-zone", "nn-tracking-sigma", "lead-integral",
                                  "adaptive-inverse"])
def test_continuation_equals_one_run(loop, name):
    model, lead, ref = loop
    whole = nnbc.simulate(model, lead, name, ref, seed=3, condition=COND, decim=10)
    cut = 7340  # a multiple of decim, inside a plateau's transient
    first = nnbc.simulate(model, lead, name, ref[:cut], seed=3, condition=COND, decim=10)
    rest = nnbc.simulate(model, lead, name, ref[cut:], condition=COND, decim=10,
                         initial_state=first.final_state)
    for f in ("t", "y", "r", "u", "diag"):
        np.testing.assert_array_equal(np.concatenate([getattr(first, f), getattr(rest, f)]),
                                      getattr(whole, f), err_msg=f)
    assert isinstance(rest.final_state, RunState) and rest.final_state.k == len(ref)
    for k in RunState.ARRAYS:
        np.testing.assert_array_equal(getattr(rest.final_state, k),
                                      getattr(whole.final_state, k), err_msg=k)
    # the integral metrics of the parts add up to the whole run's
    assert rest.metrics["iae"] + first.metrics["iae"] == pytest.approx(whole.metrics["iae"],
                                                                       rel=1e-12)
    assert rest.metrics["tv_command"] + first.metrics["tv_command"] == pytest.approx(
        whole.metrics["tv_command"], rel=1e-12)


def test_continuation_checks_its_state(loop):
    model, lead, ref = loop
    first = nnbc.simulate(model, lead, "nn-zone", ref[:1000], seed=1)
    with pytest.raises(InputError) as e:
        nnbc.simulate(model, lead, "lead-integral", ref[1000:], initial_state=first.final_state)
    assert e.value.key == "initial_state"
    with pytest.raises(InputError) as e:
        nnbc.simulate(model, lead, "nn-zone", ref[1000:], seed=2,
                      initial_state=first.final_state)
    assert e.value.key == "seed"
    with pytest.raises(InputError) as e:
        nnbc.simulate(model, lead, "nn-zone", ref[1000:], initial_state={"k": 3})
    assert e.value.key == "initial_state"


def test_condition_mapping_equals_the_scenario_runner(loop):
    """simulate(condition=...) runs what a [conditions.NAME] table of a scenario runs."""
    model, lead, ref = loop
    doc = spec.merge_defaults({
        "simulation": {"seeds": 1},
        "conditions": {"c": COND},
        "experiments": {"p": {"kind": "pulse", "duration": 2.0, "pos_start": 0.2,
                              "pos_end": 0.9, "neg_start": 1.1, "neg_end": 1.7}},
        "compensators": {"nn-zone": {}}})
    scn = spec.build(doc)
    from nnbc.studies.experiments import run_case

    rec = run_case(scn, "c", "p", "nn-zone", 0)
    res = nnbc.simulate(model, scn.lead, "nn-zone", ref, seed=0, condition=COND)
    assert res.metrics["iae"] == rec.metrics["iae"]
    assert res.metrics["tv_command"] == rec.metrics["tv_command"]


@pytest.mark.parametrize("cond, key", [
    ({"offest": 0.1}, "condition.offest"),
    ({"noise_std": -1.0}, "condition.noise_std"),
    ({"width_scale": "wide"}, "condition.width_scale"),
    ({"dropout_ms": 5.0}, "condition.dropout_ms"),
])
def test_condition_errors_name_the_key(loop, cond, key):
    model, lead, ref = loop
    with pytest.raises(InputError) as e:
        nnbc.simulate(model, lead, "constant-bias", ref, condition=cond)
    assert e.value.key == key


def test_condition_and_its_own_inputs_are_exclusive(loop):
    model, lead, ref = loop
    with pytest.raises(InputError) as e:
        nnbc.simulate(model, lead, None, ref, condition={"offset": 0.01}, edges=(0.6, 0.7))
    assert e.value.key == "edges"


def test_condition_record_is_typed():
    c = Condition.from_values("hot", {"temperature": 120, "offset": 0.01})
    assert c.temperature == 120.0 and isinstance(c.temperature, float)
    assert c.creep_rate is None
    assert c.values == {"offset": 0.01, "temperature": 120.0}
    with pytest.raises(TypeError):
        Condition(name="x", colour=1)


def test_compensator_by_name_equals_the_instance(loop):
    model, lead, ref = loop
    a = nnbc.simulate(model, lead, "nn-tracking-sigma", ref[:3000], seed=2)
    b = nnbc.simulate(model, lead, nnbc.make_compensator("nn-tracking-sigma"), ref[:3000],
                      seed=2)
    np.testing.assert_array_equal(a.u, b.u)
    with pytest.raises(InputError):
        nnbc.simulate(model, lead, "nn-nope", ref[:100])
