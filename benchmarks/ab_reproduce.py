"""Wall time of ``nnbc reproduce`` for two source trees, side by side in one run.

    git worktree add /tmp/nnbc-before REV      # e.g. the commit before a change
    python benchmarks/ab_reproduce.py /tmp/nnbc-before/src src [--rounds 3] [--out FILE]
        [--label-a REV] [--label-b REV] [--workers N]

One warm-up run per tree (numba's on-disk cache filled, files in the page cache), then
``--rounds`` rounds of one run per tree, alternately (A B A B ...), so both see the same
machine load.  Each run is the whole command as a process, ``python -m nnbc reproduce
--out DIR --quiet`` with ``PYTHONPATH`` set to the tree (its own output folder in a
temporary directory; ``--workers`` passed on if given): its wall time
(``time.perf_counter`` around the process) and its and its workers' CPU time and the
largest single process's peak memory (``os.wait4``'s resource usage).  Printed and
written to ``--out`` (default benchmarks/ab_reproduce.json): per tree the minimum,
median and maximum of each figure, and the median, minimum and maximum of the per-round
ratios A/B of the wall time (above 1: B is faster).  The machine is shared: quote the
medians and the ratio, not one run.

Recorded here (each file holds its command line and the trees' labels):
``ab_reproduce_base.json`` (A: 4e70450, B: the perf branch with main merged) and
``ab_reproduce_main.json`` (A: main 91eaabd, B: the same perf tree), both
``--rounds 3`` on the shared 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def run_once(src: str, out: Path, workers: int | None) -> dict:
    """One ``nnbc reproduce`` of tree ``src`` into ``out``: wall, user, sys [s], peak RSS
    [MiB], exit status."""
    cmd = [sys.executable, "-m", "nnbc", "reproduce", "--out", str(out), "--quiet"]
    if workers is not None:
        cmd += ["--workers", str(workers)]
    env = dict(os.environ, PYTHONPATH=str(Path(src).resolve()))
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, cwd=tempfile.gettempdir())
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    return {"wall": wall, "user": ru.ru_utime, "sys": ru.ru_stime,
            "peak_mib": ru.ru_maxrss / 1024.0, "status": proc.returncode}


def _stats(xs) -> dict:
    return {"min": min(xs), "median": statistics.median(xs), "max": max(xs)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", help="source tree A (its src folder)")
    ap.add_argument("b", help="source tree B (its src folder)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default=str(HERE / "ab_reproduce.json"))
    ap.add_argument("--label-a", default="", help="what tree A is (a revision)")
    ap.add_argument("--label-b", default="", help="what tree B is (a revision)")
    args = ap.parse_args(argv)
    runs: dict = {"a": [], "b": []}
    with tempfile.TemporaryDirectory(prefix="ab_reproduce_") as tmp:
        for key in ("a", "b"):  # warm-up, not counted
            r = run_once(getattr(args, key), Path(tmp) / key, args.workers)
            if r["status"] != 0:
                print(f"{key}: nnbc reproduce failed (status {r['status']})", file=sys.stderr)
                return 1
        for i in range(args.rounds):
            for key in ("a", "b"):
                r = run_once(getattr(args, key), Path(tmp) / key, args.workers)
                runs[key].append(r)
                print(f"round {i + 1} {key}: {r['wall']:.1f} s wall, {r['user']:.1f} s user, "
                      f"status {r['status']}", flush=True)
    ratios = [a["wall"] / b["wall"] for a, b in zip(runs["a"], runs["b"], strict=True)]
    res = {
        "command": "python benchmarks/ab_reproduce.py " + " ".join(
            argv if argv is not None else sys.argv[1:]),
        "measured": "python -m nnbc reproduce --out DIR --quiet"
                    + (f" --workers {args.workers}" if args.workers else ""),
        "a": args.a, "b": args.b, "label_a": args.label_a, "label_b": args.label_b,
        "rounds": args.rounds,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "system": platform.platform()},
        "runs": runs,
        "summary": {key: {f: _stats([r[f] for r in runs[key]])
                          for f in ("wall", "user", "sys", "peak_mib")} for key in runs},
        "wall_ratio_a_over_b": _stats(ratios),
    }
    Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
    for key in ("a", "b"):
        s = res["summary"][key]
        print(f"{key} ({getattr(args, key)}): wall median {s['wall']['median']:.1f} s "
              f"[{s['wall']['min']:.1f}, {s['wall']['max']:.1f}], user median "
              f"{s['user']['median']:.1f} s, peak {s['peak_mib']['median']:.0f} MiB")
    q = res["wall_ratio_a_over_b"]
    print(f"wall A/B: median {q['median']:.3f} [{q['min']:.3f}, {q['max']:.3f}]; "
          f"written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
