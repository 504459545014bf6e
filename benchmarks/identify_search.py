"""Speed of the default ``nnbc identify --search`` on 50 000 samples (issue #21: at most
3 minutes on 2 cores), side by side with another checkout's (the baseline).

    PYTHONPATH=src python benchmarks/identify_search.py [--baseline OTHER/src] [--n 50000]
        [--timeout 1800] [--workers 2]

The record is :func:`nnbc.identify.synthetic.hw_record` (a Hammerstein-Wiener system:
cubic input map, second-order linear block, tanh output, 1 % noise), first half
estimation, second half validation.  Each checkout runs the same command in a
subprocess (``PYTHONPATH`` set to its ``src``); the wall time, the CPU time of the
process tree, the chosen structure and the validation fit are printed and written to
``benchmarks/identify_search.json``, with the load average at the start and the end (the
machine is shared: compare the two rows of one run, not runs of different days).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"


def run(src: Path, data: Path, out: Path, workers: int, timeout: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src))
    cmd = [sys.executable, "-m", "nnbc", "identify", str(data), "--input", "u", "--output",
           "y", "--ts", "0.001", "--search", "--quiet", "--workers", str(workers),
           "--out", str(out)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
        rc, err = p.returncode, p.stderr
    except subprocess.TimeoutExpired:
        rc, err = None, f"stopped after {timeout:g} s"
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    row = {"src": str(src), "exit": rc, "wall_s": round(wall, 1),
           "cpu_s": round((after.ru_utime - before.ru_utime)
                          + (after.ru_stime - before.ru_stime), 1)}
    f = out / "identify.json"
    if rc == 0 and f.is_file():
        s = json.loads(f.read_text())
        row.update(structure=s["structure"], validation_fit=s["validation_fit_percent"],
                   candidates=len(s["search"]["ranking"]))
    else:
        row["error"] = err.strip().splitlines()[-1] if err.strip() else ""
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, default=None,
                    help="src folder of the checkout to compare with")
    ap.add_argument("--n", type=int, default=50_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=1800.0)
    ap.add_argument("--json", type=Path, default=HERE / "identify_search.json")
    a = ap.parse_args(argv)
    sys.path.insert(0, str(SRC))
    import numpy as np

    from nnbc.identify.synthetic import hw_record

    u, y = hw_record(a.n)
    rows = []
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "hw.npz"
        np.savez(data, u=u, y=y)
        for name, src in (("this", SRC), ("baseline", a.baseline)):
            if src is None:
                continue
            row = run(src.resolve(), data, Path(tmp) / f"out-{name}", a.workers, a.timeout)
            row["name"] = name
            rows.append(row)
            print(json.dumps(row), flush=True)
    res = {"n": a.n, "workers": a.workers, "cpus": os.cpu_count(),
           "load_start": [round(v, 2) for v in load0],
           "load_end": [round(v, 2) for v in os.getloadavg()], "runs": rows}
    a.json.write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
