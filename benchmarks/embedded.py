"""The exported controller on Cortex-M: code size, stack, flops per step, and a QEMU run
that must equal the host build (processor-in-the-loop by emulation).

    PYTHONPATH=src python benchmarks/embedded.py [--compensator NAME ...] [--samples N]

Per compensator (default: nn-tracking-sigma, constant-bias, lead-integral-gated,
adaptive-inverse, nn-zone):
export it for Cortex-M4F (``float``) and Cortex-M7 (``double``); record an input sequence
(reference, measured position) by closing the loop of the host build with nnbc's plant
(:mod:`nnbc.export.sil`) on a short pulse (0.5 s); build the replay harness for the host
and for the MPS2 board (arm-none-eabi-gcc, -O2, no contraction) and run it under
qemu-system-arm (mps2-an386 / mps2-an500, semihosting); compare every command bit for
bit: QEMU vs host build, host replay vs the closed-loop SIL run and, for double, vs the
compiled Python kernel (nnbc.sim.simulate).  Writes benchmarks/embedded.json and prints
a table.  Needs: apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
try:
    import nnbc  # noqa: F401
except ImportError:
    sys.path.insert(0, str(HERE.parent / "src"))

DEFAULT = ("nn-tracking-sigma", "constant-bias", "lead-integral-gated", "adaptive-inverse",
           "nn-zone")


def short_pulse(ts: float, n: int):
    from nnbc.scenario.references import make_reference

    t = np.arange(n) * ts
    dur = n * ts
    return t, make_reference(t, "pulse", {"amplitude": 1.0, "pos_start": 0.02 * dur,
                                          "pos_end": 0.4 * dur, "neg_start": 0.5 * dur,
                                          "neg_end": 0.9 * dur})


def run_one(scn, name: str, target: str, n: int, work: Path) -> dict:
    from nnbc.export import pil, sil
    from nnbc.export.c import generate, write_export
    from nnbc.sim.simulate import simulate

    real = pil.TARGETS[target][3]
    d = work / f"{name}-{target}"
    write_export(generate(scn, name, real, 0), d / "export")
    info = json.loads((d / "export" / "nnbc_export.json").read_text())
    t, ref = short_pulse(scn.plant.ts, n)
    a, b = scn.plant.edges
    lib = sil.build_shared(d / "export", d / "sil")
    ctrl = sil.CController(lib, real)
    y, u_sil, _, _, fault, k = sil.run_loop(ctrl, scn.plant, ref, np.full(n, a), np.full(n, b))
    if fault:
        raise RuntimeError(f"{name}: the SIL run faulted ({fault}) at sample {k}")
    b_dir = pil.write_harness(d / "export", d / "build", ref, y, real)
    pil.build_host(b_dir)
    host = pil.run_host(b_dir)
    tgt = pil.build_target(b_dir, target)
    qemu = pil.run_qemu(tgt["elf"], target)
    width = 16 if real == "double" else 8
    dt = np.uint64 if real == "double" else np.uint32
    fl = np.float64 if real == "double" else np.float32
    sil_bits = [format(int(v), f"0{width}x") for v in
                np.asarray(u_sil, dtype=fl).view(dt)]
    rec = {
        "compensator": name, "target": target, "real": real, "samples": n,
        "code_bytes": tgt["code_bytes"], "rodata_bytes": tgt["rodata_bytes"],
        "data_bytes": tgt["data_bytes"], "bss_bytes": tgt["bss_bytes"],
        "stack_usage": {f: v[0] for f, v in tgt["stack_usage"].items()},
        "stack_kinds": sorted({v[1] for v in tgt["stack_usage"].values()}),
        "stack_bound_bytes": tgt["stack_bound_bytes"],
        "undefined_symbols": tgt["undefined_symbols"],
        "state_bytes": tgt["state_bytes"],
        "flops_per_step": info["flops_per_step"]["total"],
        "qemu_lines": len(qemu), "qemu_status": qemu[-1] if qemu else "",
        "qemu_equals_host": qemu[:-1] == host and len(host) == n,
        "host_equals_sil": host == sil_bits,
    }
    if real == "double":
        py = simulate(scn.plant, scn.lead, scn.compensators[name], ref, seed=0,
                      u_limits=scn.u_limits)
        py_bits = [format(int(v), "016x") for v in py.u.view(np.uint64)]
        rec["qemu_equals_python_kernel"] = qemu[:-1] == py_bits
    mism = [i for i, (p, q) in enumerate(zip(qemu, host, strict=False)) if p != q]
    rec["first_mismatch"] = mism[0] if mism else None
    return rec


def main(argv=None) -> int:
    from nnbc.export import pil
    from nnbc.scenario.spec import default

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compensator", action="append", default=None)
    ap.add_argument("--samples", type=int, default=5000)
    ap.add_argument("--out", default=str(HERE / "embedded.json"))
    args = ap.parse_args(argv)
    miss = pil.missing_tools()
    if miss:
        print(f"missing {', '.join(miss)}: {pil.INSTALL}", file=sys.stderr)
        return 2
    scn = default()
    names = args.compensator or list(DEFAULT)
    rows = []
    with tempfile.TemporaryDirectory(prefix="nnbc-pil-") as tmp:
        for name in names:
            for target in pil.TARGETS:
                rows.append(run_one(scn, name, target, args.samples, Path(tmp)))
    from nnbc.fileio import atomic_write_text

    atomic_write_text(args.out, json.dumps(rows, indent=2) + "\n")
    print(f"{'compensator':22s} {'target':11s} {'real':6s} {'code B':>7s} {'rodata B':>8s} "
          f"{'stack B':>7s} {'flops':>6s}  QEMU=host  host=SIL  QEMU=kernel")
    for r in rows:
        print(f"{r['compensator']:22s} {r['target']:11s} {r['real']:6s} {r['code_bytes']:7d} "
              f"{r['rodata_bytes']:8d} {r['stack_bound_bytes']:7d} {r['flops_per_step']:6d}"
              f"  {str(r['qemu_equals_host']):9s}  {str(r['host_equals_sil']):8s}  "
              f"{r.get('qemu_equals_python_kernel', '-')}")
    print(f"written {args.out}")
    return 0 if all(r["qemu_equals_host"] and r["host_equals_sil"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
