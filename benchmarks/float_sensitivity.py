"""Where does the float export's sse_mean difference (docs/embedded.md) come from?  In
double, the nominal pulse's sse_mean of each compensator under (1) every initial weight
(NN) or parameter (others) perturbed by a relative 2^-24 (binary32 rounding), (2) a
uniform measurement disturbance of +-2^-24, binary32's resolution of a position near 1.

    PYTHONPATH=src python benchmarks/float_sensitivity.py
"""

import numpy as np

import nnbc
from nnbc.kernels.codes import Kind
from nnbc.kernels.nn import HDR
from nnbc.scenario.spec import default
from nnbc.sim.loop import Loop


def main() -> None:
    scn = default()
    t = nnbc.time_grid(8.0, scn.plant.ts)
    ref = nnbc.make_reference(t, "pulse")
    n = len(ref)
    a0, b0 = scn.plant.edges
    a, b, zero, hold = np.full(n, a0), np.full(n, b0), np.zeros(n), np.zeros(n, bool)
    for name in ("nn-tracking", "nn-tracking-sigma", "nn-zone", "constant-bias",
                 "lead-integral"):
        comp = nnbc.make_compensator(name)
        base = nnbc.simulate(scn.plant, scn.lead, comp, ref, seed=0).metrics["sse_mean"]
        rel = []
        for k in range(5):
            lp = Loop(scn.plant, scn.lead, comp, n, seed=0)
            rng = np.random.default_rng(100 + k)
            if comp.kind == Kind.NN:  # the weights only: the header holds the settings
                lp.cp[HDR:] *= 1 + rng.choice([-1, 1], lp.cp[HDR:].shape) * 2.0**-24
                m = comp.n1 + comp.n2
                lp.cs[:m] *= 1 + rng.choice([-1, 1], m) * 2.0**-24
            else:
                lp.cp[:] *= 1 + rng.choice([-1, 1], lp.cp.shape) * 2.0**-24
            lp.advance(0, ref, a, b, zero, hold)
            rel.append(lp.result(ref).metrics["sse_mean"] / base - 1)
        meas = []
        for k in range(4):
            d = np.random.default_rng(k).uniform(-1, 1, n) * 2.0**-24
            r = nnbc.simulate(scn.plant, scn.lead, comp, ref, seed=0, extra_noise=d)
            meas.append(r.metrics["sse_mean"] / base - 1)
        print(f"{name:18s} sse_mean {base:.5f}; initial values rounded: "
              + ", ".join(f"{100 * v:+.1f} %" for v in rel) + "; measurement at float "
              "resolution: " + ", ".join(f"{100 * v:+.1f} %" for v in meas))


if __name__ == "__main__":
    main()
