"""Nanoseconds per step of the classical loop (lead + constant null bias + plant):
compiled kernel vs the same kernel uncompiled (NUMBA_DISABLE_JIT=1, in a subprocess,
short run) vs the loop built from python-control blocks (nnbc.pyctrl, short run).

    PYTHONPATH=src python benchmarks/bench_loop.py [--quick] [--out benchmarks/bench_loop.json]

Prints a table and writes JSON.  Medians of repeats, all measured in this one run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _loops  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer and shorter repeats")
    ap.add_argument("--out", default=str(Path(__file__).parent / "bench_loop.json"))
    args = ap.parse_args(argv)
    from nnbc.scenario import spec as scenario

    scn = scenario.default()
    comp = scn.compensators["constant-bias"]
    n, reps = (200_000, 5) if args.quick else (800_000, 15)
    compiled = statistics.median(_loops.time_kernel(scn, comp, n, reps))
    py = statistics.median(_loops.time_uncompiled(["constant-bias"],
                                                  2000 if args.quick else 5000)["constant-bias"])
    pc = statistics.median(_loops.time_python_control(scn, 300 if args.quick else 1000,
                                                      1 if args.quick else 3))
    rows = [("compiled kernel (numba)", compiled), ("uncompiled (NUMBA_DISABLE_JIT=1)", py),
            ("python-control interconnect", pc)]
    print(f"{'classical loop (constant-bias)':34s} {'ns/step':>12s} {'x compiled':>11s} "
          f"{'real-time x':>12s}")
    for name, s in rows:
        print(f"{name:34s} {s * 1e9:12.1f} {s / compiled:11.0f} {1e-4 / s:12.1f}")
    data = {"loop": "constant-bias", "ns_per_step": {"compiled": compiled * 1e9,
                                                     "uncompiled": py * 1e9,
                                                     "python_control": pc * 1e9},
            "ratio_uncompiled": py / compiled, "ratio_python_control": pc / compiled,
            "steps": {"compiled": n, "repeats": reps}, "machine": _loops.machine()}
    _loops.write_json(Path(args.out), data)
    print(f"\npython-control / compiled = {pc / compiled:.0f}x; written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
