"""The FMUs of ``nnbc export-fmu``: export time and size, fmpy run time, and the bit
comparison with nnbc (the numbers of docs/fmu.md).

    PYTHONPATH=src python benchmarks/fmu.py [--compensator NAME] [--fmi-version 2.0|3.0]

Exports the plant, controller and loop FMUs of the paper scenario; runs the loop FMU
with fmpy over the 8 s pulse and compares its traces with the run of ``nnbc run``
(``run_case``: nominal condition, seed 0); drives the plant FMU with that run's command
and compares with ``simulate_open_loop``.  Needs ``pip install fmpy`` and a C compiler.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np


def main() -> None:
    import fmpy
    from fmpy.validation import validate_fmu

    from nnbc.export.fmu import export_fmu
    from nnbc.model.plant import simulate_open_loop
    from nnbc.scenario.spec import default
    from nnbc.studies.experiments import run_case

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compensator", default="nn-tracking-sigma")
    ap.add_argument("--fmi-version", default="2.0", choices=("2.0", "3.0"))
    args = ap.parse_args()
    scn = default()
    ts = scn.plant.ts
    with tempfile.TemporaryDirectory() as tmp:
        paths = {}
        for kind in ("plant", "controller", "loop"):
            paths[kind] = os.path.join(tmp, f"{kind}.fmu")
            t0 = time.perf_counter()
            export_fmu(kind, scn.plant, paths[kind], scenario=scn,
                       compensator=args.compensator, fmi_version=args.fmi_version)
            dt = time.perf_counter() - t0
            problems = validate_fmu(paths[kind])
            print(f"{kind:10s} export {dt:5.2f} s  {os.path.getsize(paths[kind]) / 1e3:5.1f} kB"
                  f"  fmpy.validate: {problems or 'no problem'}")
        res = run_case(scn, "nominal", "pulse", args.compensator, 0)
        n = res.y.size
        t = np.arange(n + 1) * ts
        sig = np.zeros(n + 1, dtype=[("time", float), ("ref", float)])
        sig["time"], sig["ref"] = t, np.append(res.ref, res.ref[-1])
        t0 = time.perf_counter()
        out = fmpy.simulate_fmu(paths["loop"], input=sig, output=["y", "u"],
                                output_interval=ts, stop_time=n * ts)
        dt = time.perf_counter() - t0
        same = np.array_equal(out["y"][:n], res.y) and np.array_equal(out["u"][1:], res.u)
        print(f"loop FMU, {n} samples under fmpy: {dt:.2f} s ({dt / n * 1e6:.0f} us/sample); "
              f"traces bit-identical to nnbc run: {same}")
        m = res.metrics
        print(f"  {args.compensator} pulse: sse_mean {m['sse_mean']:.6g}, iae {m['iae']:.6g}, "
              f"rms_error {m['rms_error']:.6g}, rms_command {m['rms_command']:.6g}")
        sig = np.zeros(n, dtype=[("time", float), ("u", float)])
        sig["time"], sig["u"] = t[:n], res.u
        t0 = time.perf_counter()
        out = fmpy.simulate_fmu(paths["plant"], input=sig, output=["y"], output_interval=ts,
                                stop_time=(n - 1) * ts)
        dt = time.perf_counter() - t0
        same = np.array_equal(out["y"], simulate_open_loop(scn.plant, res.u)[0])
        print(f"plant FMU driven by that command: {dt:.2f} s; bit-identical to "
              f"simulate_open_loop: {same}")


if __name__ == "__main__":
    main()
