"""Lanes (nnbc.lanes): many seeds of one NN run advanced together must give, lane by
lane, exactly the single runs of nnbc.simulate (every logged sample, metric, final state
and fault), whatever the options, conditions, faults and chunking."""

import json
import os

import numpy as np
import pytest
from sim_refs import short_pulse as _ref

from nnbc.compensators.baselines import AdaptiveInverse
from nnbc.compensators.classical import ConstantBias
from nnbc.compensators.nn import NN_VARIANTS, NNPaper, NNTracking
from nnbc.errors import InputError
from nnbc.kernels.nn import NP
from nnbc.model import environment as env
from nnbc.sim.lanes import Lanes
from nnbc.sim.simulate import Loop, simulate, simulate_lanes

SRC = os.path.join(os.path.dirname(__file__), "..", "..", "src")




def assert_same(a, b):
    """Two SimResults equal bit for bit (NaN == NaN)."""
    for k in ("t", "ref", "y", "r", "u", "diag"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert (a.fault, a.fault_time, a.cause) == (b.fault, b.fault_time, b.cause)
    assert json.dumps(a.metrics, sort_keys=True) == json.dumps(b.metrics, sort_keys=True)
    assert json.dumps(a.plateaus) == json.dumps(b.plateaus)
    assert a.meta == b.meta
    for k in a.final_state.ARRAYS:
        np.testing.assert_array_equal(getattr(a.final_state, k), getattr(b.final_state, k),
                                      err_msg=k)


@pytest.mark.parametrize("cls", NN_VARIANTS, ids=lambda c: c.name)
def test_lanes_equal_single_runs_with_every_disturbance(scn, cls):
    """Noise, quantisation, dropout, hysteresis, saturation, a drifting zone: each lane is
    its seed's single run."""
    ts = scn.plant.ts
    t, ref = _ref(1.2, ts)
    vals = {"offset": 0.02, "creep_rate": 0.05, "noise_std": 2e-3, "quantization": 1e-3,
            "hysteresis": 0.01, "dropout_start": 0.3, "dropout_ms": 20.0,
            "dropout_period": 0.4, "u_min": -2.0, "u_max": 2.5}
    kw = env.condition_inputs(vals, scn.plant, t, 0.0, None).kwargs()
    comp = cls()
    seeds = [0, 3, 5, 11, 12]
    metas = [{"seed": s, "k": i} for i, s in enumerate(seeds)]
    lanes = simulate_lanes(scn.plant, scn.lead, comp, ref, seeds, metas=metas, decim=7,
                           min_lanes=1, **kw)
    for s, m, got in zip(seeds, metas, lanes, strict=True):
        assert_same(got, simulate(scn.plant, scn.lead, comp, ref, seed=s, meta=m, decim=7,
                                  **kw))


def test_lanes_faults_freeze_each_lane_at_its_own_sample(scn):
    """A weight bound that the seeds cross at different times (and one never): each
    faulted lane stops where its single run stops, with the same final state."""
    ts = scn.plant.ts
    t, ref = _ref(3.0, ts)
    comp = NNPaper(w_bound=2.6)
    seeds = list(range(8))
    single = [simulate(scn.plant, scn.lead, comp, ref, seed=s) for s in seeds]
    times = {r.fault_time for r in single}
    assert len(times) >= 3 and any(r.fault for r in single)  # the test exercises the freeze
    lanes = simulate_lanes(scn.plant, scn.lead, comp, ref, seeds, chunk=2500, min_lanes=1)
    for a, b in zip(lanes, single, strict=True):
        assert_same(a, b)


def test_lanes_chunked_and_grouped_equal_one_call(scn):
    ts = scn.plant.ts
    t, ref = _ref(0.9, ts)
    comp = NNTracking()
    one = simulate_lanes(scn.plant, scn.lead, comp, ref, range(6), min_lanes=1)
    for chunk, width in ((1000, 0), (3000, 4), (0, 1)):
        other = simulate_lanes(scn.plant, scn.lead, comp, ref, range(6), chunk=chunk,
                               lanes=width, min_lanes=1)
        for a, b in zip(one, other, strict=True):
            assert_same(a, b)


def test_lanes_tanh_paths(scn, monkeypatch):
    """Runs whose initial weights leave the rational tanh's range, or that use the C
    library's tanh, go through the single-run kernel; in a mix the others still share
    lanes, and every result lands in its place."""
    import nnbc.sim.driver as lanes_mod

    ts = scn.plant.ts
    t, ref = _ref(0.5, ts)
    wide = NNTracking(v_range=0.25, v0_range=0.25)
    lp = [Loop(scn.plant, scn.lead, wide, len(ref), seed=s) for s in range(8)]
    small = [bool(x.cp[NP.small]) for x in lp]
    assert any(small) and not all(small)  # a mix
    sizes = []
    real = lanes_mod.Lanes
    monkeypatch.setattr(lanes_mod, "Lanes", lambda g, **k: sizes.append(len(g)) or real(g, **k))
    for comp, want in ((wide, [sum(small)]), (NNTracking(tanh="libm"), [])):
        sizes.clear()
        got = simulate_lanes(scn.plant, scn.lead, comp, ref, range(8), min_lanes=1)
        assert sizes == want
        for s, g in enumerate(got):
            assert_same(g, simulate(scn.plant, scn.lead, comp, ref, seed=s))


def test_lanes_fallback_for_other_compensators(scn):
    ts = scn.plant.ts
    t, ref = _ref(0.3, ts)
    for comp in (ConstantBias(), AdaptiveInverse()):
        got = simulate_lanes(scn.plant, scn.lead, comp, ref, [0, 1], min_lanes=1)
        for s, g in enumerate(got):
            assert_same(g, simulate(scn.plant, scn.lead, comp, ref, seed=s))


def test_lanes_reject_mixed_runs(scn):
    n = 100
    a = Loop(scn.plant, scn.lead, NNTracking(), n, seed=0)
    with pytest.raises(ValueError, match="options"):
        Lanes([a, Loop(scn.plant, scn.lead, NNTracking(S=2.0), n, seed=1)])
    with pytest.raises(ValueError, match="length"):
        Lanes([a, Loop(scn.plant, scn.lead, NNTracking(), n + 1, seed=1)])
    with pytest.raises(ValueError, match="NN"):
        Lanes([Loop(scn.plant, scn.lead, ConstantBias(), n)])
    with pytest.raises(ValueError, match="at least one"):
        Lanes([])
    with pytest.raises(ValueError, match="one meta per seed"):
        simulate_lanes(scn.plant, scn.lead, NNTracking(), np.zeros(n), [0, 1], metas=[{}])


def test_run_scenario_groups_equal_run_case(scn):
    """The scenario runner's seed groups (lanes) give what run_case gives run by run."""
    import dataclasses

    from nnbc.scenario.spec import Condition
    from nnbc.studies.experiments import run_case, run_scenario

    conds = {"nominal": scn.conditions["nominal"],
             "bias-offset-plus": scn.conditions["bias-offset-plus"],
             "noisy": Condition("noisy", offset=0.01, noise_std=1e-3)}  # cannot share lanes
    small = dataclasses.replace(
        scn, seeds=6, conditions=conds,
        experiments={"pulse": dataclasses.replace(scn.experiments["pulse"], duration=0.6)},
        compensators={k: scn.compensators[k] for k in ("constant-bias", "nn-tracking")})
    got = run_scenario(small, progress=False)
    cases = [(c, e, p, s) for c in small.conditions for e in small.experiments
             for p, comp in small.compensators.items() for s in small.seeds_for(comp)]
    assert len(got) == len(cases) == 21  # nominal + plus: 12 NN lanes; noisy: one by one
    for case, g in zip(cases, got, strict=True):
        assert_same(g, run_case(small, *case))


def test_sets_with_their_own_edges_share_lanes(scn):
    """simulate_sets: runs of several zone conditions (and references) in one call, each
    equal to its single run."""
    from nnbc.sim.simulate import ReferenceSet, simulate_sets

    ts = scn.plant.ts
    t, ref = _ref(0.8, ts)
    a0, b0 = scn.plant.edges
    ramp = np.linspace(0.0, 0.04, len(t))
    sets = [ReferenceSet(ref, [0, 1]),
            ReferenceSet(ref, [2], (a0 + 0.05, b0 + 0.05), [{"x": 1}]),
            ReferenceSet(0.5 * ref, [0, 4, 5], (a0 - ramp, b0 - ramp))]
    comp = NNTracking()
    got = simulate_sets(scn.plant, scn.lead, comp, sets, decim=3, noise_std=1e-3, lanes=4,
                        min_lanes=1)
    assert [len(g) for g in got] == [2, 1, 3]
    for st, res in zip(sets, got, strict=True):
        metas = st.metas or [None] * len(st.seeds)
        for s, m, g in zip(st.seeds, metas, res, strict=True):
            assert_same(g, simulate(scn.plant, scn.lead, comp, st.ref, edges=st.edges,
                                    seed=s, meta=m, decim=3, noise_std=1e-3))
    table = got[0].to_pandas()  # one row per run, the runs' own records
    assert list(table["seed"]) == [0, 1]
    assert list(table["iae"]) == [g.metrics["iae"] for g in got[0]]
    with pytest.raises(ValueError, match="one length"):
        simulate_sets(scn.plant, scn.lead, comp, [sets[0], ReferenceSet(ref[:-5], [0])])
    with pytest.raises(InputError, match="set 0 is a dict"):
        simulate_sets(scn.plant, scn.lead, comp, [{"ref": ref, "seeds": [0]}])


def test_read_only_inputs_reuse_the_compiled_loops(scn):
    """Read-only arrays (np.broadcast_to views, frozen user arrays) must not make numba
    compile a second specialisation of the loops (~7 s each on a cold cache)."""
    from nnbc.kernels.lanes import closed_loop_lanes
    from nnbc.kernels.loop import closed_loop

    t, ref = _ref(0.05, scn.plant.ts)
    simulate(scn.plant, scn.lead, NNTracking(), ref)
    simulate_lanes(scn.plant, scn.lead, NNTracking(), ref, range(2), min_lanes=1)
    if not hasattr(closed_loop, "signatures"):  # NUMBA_DISABLE_JIT=1: nothing is compiled
        return
    n1, n2 = len(closed_loop.signatures), len(closed_loop_lanes.signatures)
    ro = ref.copy()
    ro.flags.writeable = False
    a0, b0 = scn.plant.edges
    edges = (np.broadcast_to(a0, ro.shape), np.broadcast_to(b0, ro.shape))
    hold = np.broadcast_to(False, ro.shape)
    simulate(scn.plant, scn.lead, NNTracking(), ro, edges=edges, hold=hold)
    simulate_lanes(scn.plant, scn.lead, NNTracking(), ro, range(2), edges=edges, hold=hold,
                   min_lanes=1)
    assert (len(closed_loop.signatures), len(closed_loop_lanes.signatures)) == (n1, n2)
