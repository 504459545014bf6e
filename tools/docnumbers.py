#!/usr/bin/env python3
"""Regenerate the numbers of README.md and docs/*.md that a command produces.

    python tools/docnumbers.py                  # re-run what the blocks need, rewrite them
    python tools/docnumbers.py --time           # also re-measure the timings (idle machine!)
    python tools/docnumbers.py --time --tests   # ... and the test suite's time
    python tools/docnumbers.py --check          # exit 1 if a committed block differs
    python tools/docnumbers.py --only reproduce # one source: reproduce, robustness, times

Sources: ``nnbc reproduce`` (the README's pulse table and error ratios), ``nnbc
robustness`` (docs/robustness.md's tables and counts), and ``benchmarks/commands.json``
(every timing: wall time of each command with the 1-minute load average before and after
it and the machine; written by ``--time``, read by every run).  Each block sits between
``<!-- nnbc:begin NAME -->`` and ``<!-- nnbc:end NAME -->`` in the markdown; the
rendering is :mod:`nnbc.report.docnumbers` (render only), this script runs the commands.
The commands run from this checkout's ``src/`` in temporary folders; nothing else is
written.  ``--time`` measures ``nnbc reproduce`` cold (a fresh ``NUMBA_CACHE_DIR``) and
warm, each shipped scenario, ``nnbc robustness`` and ``nnbc heldout``: about 5 minutes
on an idle 2-core machine; ``--tests`` adds both pytest runs (see the README).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from nnbc.report import docnumbers as dn  # noqa: E402

TIMES = ROOT / "benchmarks" / "commands.json"
SOURCES = ("reproduce", "robustness", "times")
#: file -> blocks of each source it holds
FILES = {
    "README.md": {"reproduce": ("pulse-table", "ratio-nn-tracking", "ratio-nn-tracking-sigma"),
                  "times": ("reproduce-time", "test-time")},
    "docs/robustness.md": {"robustness": ("robustness-sweep", "robustness-flight",
                                          "robustness-count"),
                           "times": ("robustness-time", "scenario-times")},
    "docs/heldout.md": {"times": ("heldout-time",)},
}


def env(**extra) -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT / "src") + (os.pathsep + e["PYTHONPATH"]
                                          if e.get("PYTHONPATH") else "")
    e.update(extra)
    return e


def run(args: list[str], timed: str | None = None, times: dict | None = None, **extra):
    """Run ``python -m ARGS`` (or a list starting with an executable) from the checkout;
    with ``timed``, store its wall time and load average in ``times``."""
    cmd = args if args[0] == sys.executable else [sys.executable, "-m"] + args
    tests = "pytest" in cmd
    before = os.getloadavg()
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env(**extra), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = os.getloadavg()
    if proc.returncode != 0 and not tests:  # a failing test run is still timed (recorded)
        sys.exit(f"docnumbers: {' '.join(cmd)} failed ({proc.returncode}):\n"
                 f"{proc.stderr[-3000:]}")
    if timed is not None:
        times.setdefault("commands", {})[timed] = {
            "command": " ".join(cmd[2:] if cmd[0] == sys.executable else cmd),
            "wall_s": round(wall, 2), "load_before": [round(x, 2) for x in before],
            "load_after": [round(x, 2) for x in after],
            "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "machine": f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}",
            "exit_status": proc.returncode, "last_line": proc.stdout.strip().splitlines()[-1:]}
        print(f"  {timed}: {wall:.1f} s (load {before[0]:.1f} -> {after[0]:.1f})",
              file=sys.stderr)
    return proc


def measure(tmp: Path, times: dict, tests: bool) -> Path:
    """Re-measure every timing; returns the warm ``nnbc reproduce`` output folder."""
    rep = tmp / "reproduce"
    run(["nnbc", "reproduce", "--quiet", "--out", str(tmp / "cold")], "reproduce-cold",
        times, NUMBA_CACHE_DIR=str(tmp / "numba-cold"))
    run(["nnbc", "reproduce", "--quiet", "--out", str(tmp / "warmup")])  # fills the cache
    run(["nnbc", "reproduce", "--quiet", "--out", str(rep)], "reproduce-warm", times)
    for f in sorted((ROOT / "scenarios").glob("*.toml")):
        if f.stem != "paper":
            run(["nnbc", "run", str(f), "--quiet", "--out", str(tmp / f.stem)],
                f"run-{f.stem}", times)
    run(["nnbc", "robustness", "--quiet", "--out", str(tmp / "robustness")], "robustness",
        times)
    run(["nnbc", "heldout", "--quiet", "--workers", "2", "--out", str(tmp / "heldout")],
        "heldout", times)
    if tests:
        run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"], "pytest", times)
        run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m",
             "slow or not slow"], "pytest-all", times)
    return rep


def render(sources, tmp: Path, times: dict, rep: Path | None) -> dict[str, str]:
    new: dict[str, str] = {}
    if "reproduce" in sources:
        if rep is None:
            rep = tmp / "reproduce"
            run(["nnbc", "reproduce", "--quiet", "--no-long", "--out", str(rep)])
        recs = json.loads((rep / "metrics.json").read_text())
        new["pulse-table"] = dn.pulse_table(recs)
        new["ratio-nn-tracking"] = dn.error_ratio(recs, "nn-tracking")
        new["ratio-nn-tracking-sigma"] = dn.error_ratio(recs, "nn-tracking-sigma")
    if "robustness" in sources:
        out = tmp / "robustness"
        if not (out / "robustness.md").exists():
            run(["nnbc", "robustness", "--quiet", "--out", str(out)])
        new.update(dn.robustness_blocks((out / "robustness.md").read_text()))
    if "times" in sources:
        new["reproduce-time"] = dn.reproduce_time(times)
        new["test-time"] = dn.test_time(times)
        new["robustness-time"] = dn.timing(times, "robustness")
        new["scenario-times"] = dn.scenario_times(times)
        new["heldout-time"] = dn.timing(times, "heldout")
    return new


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--time", action="store_true", help="re-measure the timings")
    ap.add_argument("--tests", action="store_true", help="with --time: time pytest too")
    ap.add_argument("--check", action="store_true",
                    help="rewrite nothing; exit 1 if a block differs from a fresh run")
    ap.add_argument("--use", action="append", default=[], metavar="SOURCE=DIR",
                    help="render SOURCE (reproduce, robustness) from an existing output "
                         "folder of that command instead of re-running it")
    ap.add_argument("--only", default=",".join(SOURCES),
                    help=f"comma-separated sources ({', '.join(SOURCES)})")
    a = ap.parse_args(argv)
    sources = [s.strip() for s in a.only.split(",") if s.strip()]
    bad = [s for s in sources if s not in SOURCES]
    if bad:
        ap.error(f"--only: unknown source {', '.join(bad)} (choose from {', '.join(SOURCES)})")
    times = json.loads(TIMES.read_text()) if TIMES.exists() else {}
    use = dict(u.split("=", 1) for u in a.use if "=" in u)
    with tempfile.TemporaryDirectory(prefix="nnbc-docnumbers-") as d:
        tmp = Path(d)
        rep = Path(use["reproduce"]) if "reproduce" in use else None
        if "robustness" in use:
            (tmp / "robustness").symlink_to(Path(use["robustness"]).resolve())
        if a.time:
            rep = measure(tmp, times, a.tests)
            TIMES.write_text(json.dumps(times, indent=1, sort_keys=True) + "\n")
        new = render(sources, tmp, times, rep)
    differ = []
    for rel, by_source in FILES.items():
        path = ROOT / rel
        names = [n for s in sources for n in by_source.get(s, ())]
        if not names:
            continue
        text = path.read_text(encoding="utf-8")
        out = dn.replace_blocks(text, {n: new[n] for n in names})
        if out != text:
            old = dn.blocks(text)
            changed = [n for n in names if dn.blocks(out)[n] != old.get(n)]
            differ.append(f"{rel}: {', '.join(changed)}")
            if not a.check:
                path.write_text(out, encoding="utf-8")
    for line in differ:
        print(("differs: " if a.check else "rewrote: ") + line)
    return 1 if (a.check and differ) else 0


if __name__ == "__main__":
    sys.exit(main())
