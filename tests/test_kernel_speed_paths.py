"""The fast paths change no number: compiled == plain Python (NUMBA_DISABLE_JIT=1), the
paper-structure fast path == the generic path, chunked long runs == simulate."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nnbc.compensators import COMPENSATORS
from nnbc.compensators.classical import ConstantBias, LeadIntegral
from nnbc.model.plant import HWModel
from nnbc.sim.longrun import experiment_reference, run_long
from nnbc.sim.simulate import simulate
from nnbc.studies import scenario

SRC = str(Path(__file__).resolve().parents[1] / "src")

_SCRIPT = r"""
import json, sys
import numpy as np
from nnbc.studies import scenario
from nnbc.compensators import COMPENSATORS
from nnbc.sim.simulate import simulate
scn = scenario.default()
n = int(sys.argv[1])
t = np.arange(n) * 1e-4
ref = np.where(t > 0.01, 1.0, 0.0) + 0.4 * np.sin(2 * np.pi * 7 * t)
out = {}
for name, cls in sorted(COMPENSATORS.items()):
    for noise in (0.0, 0.01):
        r = simulate(scn.plant, scn.lead, cls(), ref, noise_std=noise, seed=3, decim=3,
                     quant=1e-4 if noise else 0.0, hysteresis=0.002 if noise else 0.0)
        key = f"{name}/{noise}"
        out[key] = {k: getattr(r, k).tobytes().hex() for k in ("y", "r", "u", "diag")}
        out[key]["acc"] = json.dumps(r.metrics, sort_keys=True)
print(json.dumps(out))
"""


def _run(jit: bool, n: int):
    env = dict(os.environ, PYTHONPATH=SRC)
    if not jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    p = subprocess.run([sys.executable, "-c", _SCRIPT, str(n)], env=env, capture_output=True,
                       text=True, timeout=300, check=True)
    return json.loads(p.stdout)


def test_compiled_equals_uncompiled_bit_for_bit():
    n = 1500
    jit, py = _run(True, n), _run(False, n)
    assert set(jit) == set(py) and len(jit) == 2 * len(COMPENSATORS)
    for key in jit:
        assert jit[key] == py[key], key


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
    ref_fn, n = experiment_reference(exp, scn.plant.ts)
    t, ref = exp.reference(scn.plant.ts)
    assert len(ref) == n
    comp = LeadIntegral()
    full = simulate(scn.plant, scn.lead, comp, ref, noise_std=noise, seed=5, decim=10)
    long = run_long(scn.plant, scn.lead, comp, ref_fn, n, noise_std=noise, seed=5, decim=10,
                    chunk=7777)
    for k in ("t", "ref", "y", "r", "u", "diag"):
        np.testing.assert_array_equal(getattr(long, k), getattr(full, k), err_msg=k)
    assert long.metrics == full.metrics
