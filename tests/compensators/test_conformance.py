"""One conformance suite over every registered compensator (``nnbc.COMPENSATORS``):
chunked runs equal one call, lanes equal single runs, packing is deterministic, faults are
reported with their time and cause and the logs cut there."""

import dataclasses

import numpy as np
import pytest

from nnbc.compensators import COMPENSATORS, Context
from nnbc.kernels.codes import Fault as FaultCause
from nnbc.model.environment import condition_inputs
from nnbc.sim.simulate import rngs, simulate, simulate_lanes

NAMES = sorted(COMPENSATORS)
N = 2000
VALS = {"temperature": 30.0, "temperature_end": 110.0, "noise_std": 0.002,
        "hysteresis": 0.02, "quantization": 5e-4, "dropout_start": 0.05, "dropout_ms": 5.0,
        "spike_time": 0.12, "spike_amplitude": 0.2}



def _ref(ts):
    t = np.arange(N) * ts
    return 0.6 * (t > 0.01) - 0.9 * (t > 0.12) + 0.05 * np.sin(2 * np.pi * 9 * t)


def _same(a, b):
    for k in ("t", "ref", "y", "r", "u", "diag"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.metrics == b.metrics and a.fault == b.fault
    for k in a.final_state.ARRAYS:
        assert np.array_equal(getattr(a.final_state, k), getattr(b.final_state, k),
                              equal_nan=True), k


def test_registry_is_complete_and_ordered():
    # the order of every report and table (not the order of the imports)
    assert list(COMPENSATORS)[:11] == [
        "constant-bias", "lead-integral", "lead-integral-gated", "oracle-inverse",
        "adaptive-inverse", "nn-paper", "nn-sat", "nn-selmic-lewis", "nn-tracking",
        "nn-tracking-sigma", "nn-zone"]
    for name, cls in COMPENSATORS.items():
        assert cls.name == name and dataclasses.is_dataclass(cls)


@pytest.mark.parametrize("name", NAMES)
def test_chunked_equals_one_call(scn, name):
    ref = _ref(scn.plant.ts)
    kw = condition_inputs(VALS, scn.plant, np.arange(N) * scn.plant.ts).kwargs()
    comp = COMPENSATORS[name]()
    one = simulate(scn.plant, scn.lead, comp, ref, seed=4, decim=3, **kw)
    for chunk in (3, 300, 999):
        _same(one, simulate(scn.plant, scn.lead, comp, ref, seed=4, decim=3, chunk=chunk, **kw))


@pytest.mark.parametrize("name", NAMES)
def test_lanes_equal_single_runs(scn, name):
    ref = _ref(scn.plant.ts)
    comp = COMPENSATORS[name]()
    got = simulate_lanes(scn.plant, scn.lead, comp, ref, [0, 5, 9], noise_std=1e-3,
                         hysteresis=0.01, min_lanes=1, chunk=700)
    for s, res in zip([0, 5, 9], got, strict=True):
        _same(simulate(scn.plant, scn.lead, comp, ref, seed=s, noise_std=1e-3,
                       hysteresis=0.01), res)


@pytest.mark.parametrize("name", NAMES)
def test_pack_is_deterministic(scn, name):
    comp = COMPENSATORS[name]()
    ctx = Context(plant=scn.plant, lead=scn.lead, ts=scn.plant.ts)
    p1, s1 = comp.pack(ctx, rngs(3)[0])
    p2, s2 = comp.pack(ctx, rngs(3)[0])
    p3, _ = comp.pack(ctx, rngs(4)[0])
    assert np.array_equal(p1, p2) and np.array_equal(s1, s2)
    assert np.all(np.isfinite(p1)) and np.all(np.isfinite(s1))
    assert np.array_equal(p1, p3) != comp.stochastic  # only the stochastic ones draw weights
    assert comp.kernel_settings(p1) == comp.kernel_settings(p2)


@pytest.mark.parametrize("name", NAMES)
def test_faults_are_reported_and_cut(scn, name):
    """A step of absurd size drives the loop past the float range: every compensator
    must stop the run there and say why, with the logs cut at the fault."""
    ref = 1e300 * (np.arange(N) > 20)
    with np.errstate(all="ignore"):
        res = simulate(scn.plant, scn.lead, COMPENSATORS[name](), ref, seed=1, decim=7)
    assert res.diverged and res.fault_cause != FaultCause.NONE
    assert res.cause == res.fault_cause.description
    k = round(res.fault_time / scn.plant.ts)
    assert 0 <= k < N and len(res.u) == (k + 6) // 7 == len(res.t)
    assert np.all(np.isfinite(res.y)) and np.all(np.isfinite(res.u))
