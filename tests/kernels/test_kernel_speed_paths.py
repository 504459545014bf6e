"""The fast paths change no number: the paper-structure fast path == the generic path,
chunked long runs == simulate (compiled == uncompiled: tests/kernels/test_uncompiled.py)."""

from pathlib import Path

import numpy as np
import pytest

from nnbc.compensators.classical import ConstantBias, LeadIntegral
from nnbc.model.plant import HWModel
from nnbc.scenario import spec as scenario
from nnbc.sim.simulate import run_long, simulate

SRC = str(Path(__file__).resolve().parents[2] / "src")

@pytest.mark.parametrize("comp", [ConstantBias(), LeadIntegral()])
def test_fast_path_equals_generic_path(comp):
    scn = scenario.default()
    n = 20000
    t = np.arange(n) * 1e-4
    ref = np.where(t > 0.01, 1.0, 0.0) + 0.4 * np.sin(2 * np.pi * 3 * t)
    fast = simulate(scn.plant, scn.lead, comp, ref, noise_std=0.003, seed=1)
    # an extra trailing zero in num and den: same model, one more (always zero) state,
    # so the kernel takes the generic path
    p = scn.plant
    twin = HWModel(ts=p.ts, num=tuple(p.num) + (0.0,), den=tuple(p.den) + (0.0, 0.0),
                   input_nl=p.input_nl, input_params=p.input_params,
                   output_nl=p.output_nl, output_params=p.output_params)
    assert len(twin.initial_state()) != len(p.initial_state())
    gen = simulate(twin, scn.lead, comp, ref, model=p, noise_std=0.003, seed=1)
    for k in ("y", "r", "u", "diag"):
        np.testing.assert_array_equal(getattr(fast, k), getattr(gen, k), err_msg=k)
    assert fast.metrics == gen.metrics


@pytest.mark.parametrize("noise", [0.0, 0.005])
def test_long_run_in_chunks_equals_simulate(noise):
    scn = scenario.default()
    exp = scn.experiments["pulse"]
    ref_fn, n = exp.reference_fn(scn.plant.ts)
    t, ref = exp.reference(scn.plant.ts)
    assert len(ref) == n
    comp = LeadIntegral()
    full = simulate(scn.plant, scn.lead, comp, ref, noise_std=noise, seed=5, decim=10)
    long = run_long(scn.plant, scn.lead, comp, ref_fn, n, noise_std=noise, seed=5, decim=10,
                    chunk=7777)
    for k in ("t", "ref", "y", "r", "u", "diag"):
        np.testing.assert_array_equal(getattr(long, k), getattr(full, k), err_msg=k)
    assert long.metrics == full.metrics
