"""The runs compared compiled against plain Python (``NUMBA_DISABLE_JIT=1``) by
test_uncompiled.py: every registered compensator with every disturbance, the NN variants
in lanes, the general plant path, a streamed long run.  ``python _uncompiled_run.py OUT.npz``
saves them (the test runs it once, uncompiled, in a subprocess)."""

import json
import sys

import numpy as np

from nnbc.compensators import BUILT_IN, COMPENSATORS, NN_VARIANTS
from nnbc.model.environment import condition_inputs
from nnbc.model.plant import HWModel
from nnbc.scenario.spec import default
from nnbc.sim.simulate import run_long, simulate, simulate_lanes

N = 1000
#: every disturbance of the condition models at once
VALS = {"temperature": 40.0, "temperature_end": 120.0, "pressure": 1.0,
        "pressure_step": 0.8, "pressure_step_time": 0.08, "creep_rate": 0.05,
        "hysteresis": 0.03, "noise_std": 0.003, "quantization": 0.001,
        "u_min": 0.1, "u_max": 1.3, "dropout_start": 0.05, "dropout_ms": 5.0,
        "spike_time": 0.07, "spike_amplitude": 0.3}


def _put(out, key, res):
    for k in ("y", "r", "u", "diag"):
        out[f"{key}.{k}"] = getattr(res, k)
    out[f"{key}.metrics"] = np.array(json.dumps(res.metrics, sort_keys=True))  # exact reprs
    for k in res.final_state.ARRAYS:
        out[f"{key}.state.{k}"] = getattr(res.final_state, k)


def runs() -> dict:
    scn = default()
    t = np.arange(N) * scn.plant.ts
    ref = 0.5 * np.sin(2 * np.pi * 5 * t) + 0.3 * (t > 0.05)
    kw = condition_inputs(VALS, scn.plant, t).kwargs()
    out = {}
    for cls in BUILT_IN:  # (not COMPENSATORS: a test may have registered its own)
        name = cls.name
        _put(out, f"all/{name}", simulate(scn.plant, scn.lead, cls(), ref, seed=7, decim=3,
                                          **kw))
    for cls in NN_VARIANTS:  # lanes (min_lanes=1: a lane group even for three seeds)
        for s, res in enumerate(simulate_lanes(scn.plant, scn.lead, cls(), ref, [0, 1],
                                               noise_std=1e-3, min_lanes=1)):
            _put(out, f"lanes/{cls.name}/{s}", res)
    printed = HWModel(input_nl="deadzone-printed")  # the general plant path
    for name in ("constant-bias", "nn-tracking"):
        _put(out, f"general/{name}", simulate(printed, scn.lead, COMPENSATORS[name](), ref,
                                              seed=3, noise_std=1e-3))
    _put(out, "long/nn-tracking-sigma",
         run_long(scn.plant, scn.lead, COMPENSATORS["nn-tracking-sigma"](),
                  lambda tt: np.sin(2 * np.pi * tt), 3000, noise_std=1e-3, decim=10,
                  chunk=700))
    return out


def compiled() -> bool:
    from nnbc.kernels.loop import closed_loop

    return hasattr(closed_loop, "py_func")  # a numba dispatcher, not the Python function


if __name__ == "__main__":
    np.savez(sys.argv[1], jit=np.array(compiled()), **runs())
