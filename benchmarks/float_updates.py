"""Float export of nn-tracking-sigma: how many NN2 weight updates round to nothing?

    PYTHONPATH=src python benchmarks/float_updates.py

Closes the loop of the double and the float export (host build, nnbc's plant, the
nominal pulse) and counts, on the +1 plateau t in [2.5, 3) s, the forward-Euler updates
of Wi that leave a weight unchanged (docs/embedded.md, float results).
"""

from __future__ import annotations

import ctypes
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
try:
    import nnbc  # noqa: F401
except ImportError:
    sys.path.insert(0, str(HERE.parent / "src"))


def main() -> int:
    from nnbc.export import sil
    from nnbc.export.c import generate, write_export
    from nnbc.kernels.plant import input_nl, lin_step, output_nl
    from nnbc.scenario.spec import default

    scn = default()
    comp = scn.compensators["nn-tracking-sigma"]
    _, ref = scn.experiments["pulse"].reference(scn.plant.ts)
    a, b = scn.plant.edges
    k0, k1 = 25_000, 30_000
    with tempfile.TemporaryDirectory() as tmp:
        for real, dt in (("double", np.float64), ("float", np.float32)):
            d = Path(tmp) / real
            write_export(generate(scn, "nn-tracking-sigma", real, 0), d)
            ctrl = sil.CController(sil.build_shared(d, d / "b"), real)
            rs = np.dtype(dt).itemsize
            off = rs * (1 + comp.n1)  # struct: lead_z, W[n1], Wi[n2], ...
            pk = scn.plant.pack()
            z = scn.plant.initial_state()
            ctrl.init()
            same = total = 0
            prev = None
            for k in range(k1):
                y = output_nl(pk.out_kind, pk.out_par, z[0])
                u = ctrl.step(ref[k], y)
                lin_step(pk.num, pk.den, z, input_nl(pk.in_kind, pk.in_par, u, a, b))
                if k >= k0:
                    cur = np.frombuffer(ctypes.string_at(ctrl.ptr.value + off, rs * comp.n2),
                                        dtype=dt).copy()
                    if prev is not None:
                        same += int(np.sum(cur == prev))
                        total += comp.n2
                    prev = cur
            print(f"{real}: {same}/{total} = {same / total:.4%} of the Wi updates on "
                  f"t in [{k0 * scn.plant.ts:g}, {k1 * scn.plant.ts:g}) s left the weight "
                  "unchanged")
    return 0


if __name__ == "__main__":
    sys.exit(main())
