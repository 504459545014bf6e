"""Helper of test_bitexact.py: run the short all-features simulation and save it.

Usage: python _bitexact_run.py OUT.npz   (run with NUMBA_DISABLE_JIT=1 for the
uncompiled reference)."""

import sys

import numpy as np

from nnbc.compensators.classical import ConstantBias, LeadIntegral
from nnbc.model.environment import condition_inputs
from nnbc.sim.simulate import simulate
from nnbc.studies.scenario import default

N = 3000
VALS = {"temperature": 40.0, "temperature_end": 120.0, "pressure": 1.0,
        "pressure_step": 0.8, "pressure_step_time": 0.15, "creep_rate": 0.05,
        "hysteresis": 0.03, "noise_std": 0.003, "quantization": 0.001,
        "u_min": 0.1, "u_max": 1.3, "dropout_start": 0.1, "dropout_ms": 5.0,
        "spike_time": 0.2, "spike_amplitude": 0.3}


def runs():
    scn = default()
    t = np.arange(N) * scn.plant.ts
    ref = 0.5 * np.sin(2 * np.pi * 5 * t) + 0.3 * (t > 0.05)
    kw, _ = condition_inputs(VALS, scn.plant, t)
    out = {}
    for comp in (ConstantBias(), LeadIntegral(wi=20.0)):
        res = simulate(scn.plant, scn.lead, comp, ref, seed=7, decim=3, **kw)
        for k in ("y", "r", "u", "diag"):
            out[f"{comp.name}.{k}"] = getattr(res, k)
        out[f"{comp.name}.metrics"] = np.array([res.metrics[m] for m in
                                                ("iae", "ise", "max_abs_error",
                                                 "rms_command", "tv_command")])
        for k, v in res.final_state.items():
            out[f"{comp.name}.state.{k}"] = v
    return out


def compiled() -> bool:
    from nnbc.kernels.loop import closed_loop

    return hasattr(closed_loop, "py_func")  # a numba dispatcher, not the Python function


if __name__ == "__main__":
    np.savez(sys.argv[1], jit=np.array(compiled()), **runs())
