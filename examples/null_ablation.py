"""nn-null's ablation (docs/null.md): the network inverse against the two-edge inverse,
with lead-integral and nn-zone, on the paper's pulse and sine (the tuning set) under each
valve null shape.  Prints the Markdown table of docs/null.md.

    PYTHONPATH=src python examples/null_ablation.py
"""

import dataclasses

from nnbc.compensators import make_compensator
from nnbc.scenario.spec import Condition, default
from nnbc.studies.experiments import run_case

CONDITIONS = {"ideal": {}, "smooth": {"null_shape": "smooth"},
              "overlap": {"null_shape": "overlap"}, "underlap": {"null_shape": "underlap"},
              "side0.5": {"side_gain_ratio": 0.5}, "flow0.5": {"flow_gain": 0.5},
              "overlap+0.05": {"null_shape": "overlap", "offset": 0.05}}
COMPENSATORS = {"network": ("nn-null", {}), "two-edge": ("nn-null", {"inverse": "two-edge"}),
                "lead-integral": ("lead-integral", {}), "nn-zone": ("nn-zone", {})}


def main():
    conds = {k: Condition(k, v.get("offset", 0.0),
                          {kk: vv for kk, vv in v.items() if kk != "offset"})
             for k, v in CONDITIONS.items()}
    comps = {k: make_compensator(n, o) for k, (n, o) in COMPENSATORS.items()}
    scn = dataclasses.replace(default(), conditions=conds, compensators=comps)
    print("| null shape | inverse / compensator | pulse IAE | pulse sse | pulse TV | sine IAE "
          "| sine TV | edges identified (pulse: lower, upper) |")
    print("|---|---|---|---|---|---|---|---|")
    for c in conds:
        for p in comps:
            rp, rs = run_case(scn, c, "pulse", p, 0), run_case(scn, c, "sine", p, 0)
            mp, ms = rp.metrics, rs.metrics
            flags = f"{int(mp['edge_lower_identified'])}{int(mp['edge_upper_identified'])}"
            fault = " fault" if rp.fault or rs.fault else ""
            print(f"| {c} | {p} | {mp['iae']:.4f} | {mp['sse_mean']:.2e} | "
                  f"{mp['tv_command']:.1f} | {ms['iae']:.4f} | {ms['tv_command']:.1f} | "
                  f"{flags}{fault} |", flush=True)


if __name__ == "__main__":
    main()
