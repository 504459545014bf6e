"""Parameter drift of nn-tracking on a rich reference (docs/robustness.md, "Flight").

Runs an NN compensator (default nn-tracking; pass e.g. ``nn-tracking-sigma``) with seed
0, the nominal zone, no noise and no thermal drift, for 600 s on the flight-like profile
of ``nnbc robustness`` and on the repeated pulse train of the divergence check, and
prints, per 100 s, the spread of the command's sample-to-sample change and the largest
compensation |u - r|.

    PYTHONPATH=src python examples/nn_tracking_drift.py [NAME]     (about 30 s)
"""

import sys

import numpy as np

from nnbc.scenario import spec as scenario
from nnbc.scenario.references import make_reference, time_grid
from nnbc.studies.robustness import flight_reference, simulate_streamed

NAME = sys.argv[1] if len(sys.argv) > 1 else "nn-tracking"

scn = scenario.build({"compensators": {NAME: {}}})
DURATION = 600.0
_, flight, _ = flight_reference(DURATION, scn.plant.ts)
pulses = make_reference(time_grid(DURATION, scn.plant.ts), "pulse", {"period": 8.0})
print("reference        | std(diff u) per 100 s              | max |u - r| per 100 s")
for label, ref in (("flight profile", flight), ("repeated pulse", pulses)):
    res = simulate_streamed(scn.plant, scn.lead, scn.compensators[NAME], ref, {},
                            seed=0, decim=1)
    w = len(res.u) // 6
    du = [np.std(np.diff(res.u[i * w:(i + 1) * w])) for i in range(6)]
    comp = [np.max(np.abs(res.diag[i * w:(i + 1) * w, 0])) for i in range(6)]
    print(f"{label:16s} | {' '.join(f'{v:.3f}' for v in du)} | "
          f"{' '.join(f'{v:.2f}' for v in comp)}")
