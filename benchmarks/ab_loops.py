"""ns/step of every loop of two source trees, side by side in one run (a redesign must keep
every loop within 5 % of before, and its cold compile time not worse).

    git worktree add /tmp/nnbc-before REV      # e.g. the commit before a redesign
    python benchmarks/ab_loops.py /tmp/nnbc-before/src src [--rounds 5] [--out FILE]

Each round runs one subprocess per tree, alternately (A B A B ...), so both see the same
machine load; each subprocess times every loop with ``time.thread_time`` (CPU time of the
timing thread: robust against other processes on a shared machine) and keeps its best of
three repeats.  Printed: the median over rounds per tree and the median of the per-round
ratios B/A.  ``--cold`` also times the first call of every loop with an empty numba cache
(``NUMBA_CACHE_DIR`` set to a fresh folder), i.e. the compilation.  Works for trees
before and after the layered layout (nnbc.simulate or nnbc.sim.loop).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

LOOPS = ("constant-bias", "lead-integral", "oracle-inverse", "adaptive-inverse", "nn-paper",
         "nn-sat", "nn-selmic-lewis", "nn-tracking", "nn-tracking-sigma", "nn-zone")

_SCRIPT = r"""
import json, sys, time
import numpy as np
try:
    from nnbc.sim.loop import Loop
    from nnbc.sim.lanes import Lanes
    try:
        from nnbc.scenario import spec as scenario
    except ImportError:  # the layers before the scenario layer
        from nnbc.studies import scenario
except ImportError:  # the flat layout before the layers
    from nnbc.simulate import Loop
    from nnbc.lanes import Lanes
    from nnbc import scenario
n, cold = int(sys.argv[1]), sys.argv[2] == "1"
names = sys.argv[3].split(",")
scn = scenario.default()
t = np.arange(n) * scn.plant.ts
ref = np.where((t % 4.0) < 2.0, 1.0, -1.0) * ((t % 2.0) > 0.5) + 0.05 * np.sin(4.4 * t)
a0, b0 = scn.plant.edges
a, b = np.full(n, a0), np.full(n, b0)
noise, hold = np.zeros(n), np.zeros(n, dtype=np.bool_)
out = {}
def first(f):
    t0 = time.perf_counter(); f(); return time.perf_counter() - t0
for name in names:
    comp = scn.compensators[name]
    c = first(lambda: Loop(scn.plant, scn.lead, comp, 100, decim=1000).advance(
        0, ref[:100], a[:100], b[:100], noise[:100], hold[:100]))
    if cold:
        out["compile/" + name] = c
    best = []
    for _ in range(3):
        lp = Loop(scn.plant, scn.lead, comp, n, decim=1000)
        t0 = time.thread_time(); lp.advance(0, ref, a, b, noise, hold)
        best.append((time.thread_time() - t0) / n * 1e9)
    out[name] = min(best)
comp = scn.compensators["nn-tracking-sigma"]
for B in (20, 60):
    m = max(1000, n // 10)
    def lanes():
        return Lanes([Loop(scn.plant, scn.lead, comp, m, seed=s, decim=1000) for s in range(B)])
    c = first(lambda: lanes().advance(0, ref[:100], a[:100], b[:100], np.empty((0, B)), hold[:100]))
    if cold and B == 20:
        out["compile/lanes"] = c
    best = []
    for _ in range(3):
        ln = lanes()
        t0 = time.thread_time(); ln.advance(0, ref[:m], a[:m], b[:m], np.empty((0, B)), hold[:m])
        best.append((time.thread_time() - t0) / (m * B) * 1e9)
    out[f"lanes-{B}"] = min(best)
print(json.dumps(out))
"""


def _run(src: str, n: int, cold: bool) -> dict:
    env = dict(os.environ, PYTHONPATH=str(Path(src).resolve()))
    with tempfile.TemporaryDirectory() as cache:
        if cold:
            env["NUMBA_CACHE_DIR"] = cache
        p = subprocess.run([sys.executable, "-c", _SCRIPT, str(n), "1" if cold else "0",
                            ",".join(LOOPS)], env=env, capture_output=True, text=True,
                           check=True, timeout=3600)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", help="src folder of tree A (before)")
    ap.add_argument("b", help="src folder of tree B (after)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--cold", action="store_true", help="also time compilation (empty cache)")
    ap.add_argument("--out", default=None, help="write the numbers as JSON")
    args = ap.parse_args(argv)
    for src in (args.a, args.b):  # warm the caches (and compile) once
        _run(src, 2000, False)
    rows = {"a": [], "b": []}
    for _ in range(args.rounds):
        rows["a"].append(_run(args.a, args.steps, args.cold))
        rows["b"].append(_run(args.b, args.steps, args.cold))
    keys = list(rows["a"][0])
    res = {}
    print(f"{'loop':28s} {'A ns/step':>10s} {'B ns/step':>10s} {'B/A':>7s}   (median of "
          f"{args.rounds} rounds; compile rows in s)")
    for k in keys:
        a = statistics.median(r[k] for r in rows["a"])
        b = statistics.median(r[k] for r in rows["b"])
        ratio = statistics.median(rb[k] / ra[k] for ra, rb in zip(rows["a"], rows["b"],
                                                                   strict=True))
        res[k] = {"a": a, "b": b, "ratio": ratio}
        print(f"{k:28s} {a:10.1f} {b:10.1f} {ratio:7.3f}")
    if args.out:
        Path(args.out).write_text(json.dumps({"a": args.a, "b": args.b, "steps": args.steps,
                                              "rounds": args.rounds, "loops": res,
                                              "load_average": os.getloadavg()}, indent=1)
                                  + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
