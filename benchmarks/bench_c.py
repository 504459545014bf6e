"""Host speed of the exported C controller step next to the numba kernel.

    PYTHONPATH=src python benchmarks/bench_c.py [--steps N] [--repeats R]

Per compensator (default: constant-bias, lead-integral-gated, adaptive-inverse,
nn-tracking-sigma, nn-zone) and per paper experiment (the scenario's ``pulse`` and
``sine``, nominal condition): the C step (``nnbc export-c``, double, built with ``cc -O2
-ffp-contract=off``) timed in C over ``N`` steps of the experiment's recorded
closed-loop inputs (reference and measured position of the C loop with nnbc's plant,
the whole experiment, cycled), median of ``R`` repeats, also built with ``-O3
-march=native`` (still no contraction: the same bits, checked).  The inputs matter: the
C library's tanh has argument-dependent fast paths (issue #20: on a synthetic sequence
93 % of nn-zone's tanh arguments took glibc's fast path, on the paper pulse 10 %);
and the numba closed loop (``nnbc.kernels.loop.closed_loop``: the same controller plus
the plant, the sensor model and the running metrics) in ns per simulated step, timed as
``benchmarks/bench.py`` does (``_loops.time_kernel``).  The numba loop's cost with the
controller alone is not separable from the loop's; the constant-bias row gives the
loop's baseline.  Writes benchmarks/bench_c.json.  The machine is shared: quote ratios
measured in one run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import _loops  # noqa: E402

#: The paper's experiments the C steps are timed on (nominal condition).
EXPERIMENTS = ("pulse", "sine")

NAMES = ("constant-bias", "lead-integral-gated", "adaptive-inverse", "nn-tracking-sigma",
         "nn-zone")


def measure(names=None, steps: int = 2_000_000, repeats: int = 5) -> dict:
    """Per compensator: the C step's ns (``-O2`` and ``-O3 -march=native``, same bits
    checked) and the numba closed loop's ns per step, measured one after the other."""
    from nnbc.export import pil, sil
    from nnbc.export.c import generate, write_export
    from nnbc.scenario.spec import default

    scn = default()
    rows = {}
    with tempfile.TemporaryDirectory(prefix="nnbc-benchc-") as tmp:
        for name in names or NAMES:
            d = Path(tmp) / name
            write_export(generate(scn, name, "double", 0), d / "export")
            ctrl = sil.CController(sil.build_shared(d / "export", d / "sil"), "double")
            row = {}
            for exp in EXPERIMENTS:
                t, ref = scn.experiments[exp].reference(scn.plant.ts)
                a, b = (np.broadcast_to(np.asarray(e, dtype=float), ref.shape) for e in
                        scn.conditions["nominal"].edges(scn.plant, t))
                y, *_ = sil.run_loop(ctrl, scn.plant, ref, np.array(a), np.array(b))
                bd = pil.write_harness(d / "export", d / exp, ref, y, "double")
                pil.build_host(bd)
                # -O3 -march=native: vectorised, still without contraction (same bits)
                pil.build_host(bd, extra=("-O3", "-march=native"), name="replay_native")
                same = pil.run_host(bd) == pil.run_host(bd, "replay_native")
                c_ns, c3_ns = [], []
                for _ in range(repeats):
                    c_ns.append(pil.bench_host(bd, steps))
                    c3_ns.append(pil.bench_host(bd, steps, "replay_native"))
                row[exp] = {"c_step_ns": statistics.median(c_ns), "c_step_ns_min": min(c_ns),
                            "c_native_step_ns": statistics.median(c3_ns),
                            "c_native_same_bits": same, "samples": int(len(ref))}
            k_ns = [v * 1e9 for v in _loops.time_kernel(scn, scn.compensators[name],
                                                          200_000, repeats)]
            rows[name] = {"experiments": row,
                          "c_step_ns": max(r["c_step_ns"] for r in row.values()),
                          "c_native_step_ns": max(r["c_native_step_ns"] for r in row.values()),
                          "c_native_same_bits": all(r["c_native_same_bits"]
                                                    for r in row.values()),
                          "numba_loop_ns": statistics.median(k_ns),
                          "numba_loop_ns_min": min(k_ns), "repeats": repeats,
                          "c_steps": steps, "numba_steps": 200_000}
    return rows


def print_rows(rows: dict) -> None:
    print(f"{'compensator':22s} {'experiment':10s} {'C -O2 ns':>9s} {'C -O3 native ns':>16s} "
          f"{'same bits':>9s} {'numba loop ns/step':>19s}")
    for name, r in rows.items():
        for exp, e in r.get("experiments", {}).items():
            print(f"{name:22s} {exp:10s} {e['c_step_ns']:9.1f} {e['c_native_step_ns']:16.1f} "
                  f"{str(e['c_native_same_bits']):>9s} {r['numba_loop_ns']:19.1f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2_000_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--compensator", action="append", default=None)
    ap.add_argument("--out", default=str(HERE / "bench_c.json"))
    args = ap.parse_args(argv)
    rows = measure(args.compensator, args.steps, args.repeats)
    from nnbc.fileio import atomic_write_text

    atomic_write_text(args.out, json.dumps(rows, indent=2) + "\n")
    print_rows(rows)
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
