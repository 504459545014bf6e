"""The speed benchmark: every closed loop, sweeps, start-up, long-run memory.

    PYTHONPATH=src python benchmarks/bench.py [--quick]

Prints one table and writes benchmarks/results.json.  Per loop (every compensator of the
built-in scenario, plus the NN compensators with ``tanh = "libm"``): nanoseconds per
simulated step of the compiled kernel (median of repeats of an 8 s run, logging every
1000th sample), the real-time factor, the ratio to the same kernel uncompiled
(NUMBA_DISABLE_JIT=1, short run, in a subprocess) and, for the classical loop, to
python-control's interconnect + input_output_response (short run).  Then: sweep
throughput in runs per second at 1 and 2 worker processes, cold and warm wall time of
``nnbc reproduce``, the peak memory of a one-hour (36e6-step) run, and (part ``c``,
needs a C compiler) the exported C controller step's ns next to the numba loop's
(:mod:`bench_c`).  Everything is measured in this one run, side by side: quote ratios,
the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _loops  # noqa: E402

HERE = Path(__file__).resolve().parent
#: lanes per call in the lanes timing: the built-in scenario's 20 seeds, and its 3
#: conditions x 20 seeds (what the scenario runner puts in one call)
LANES = (20, 60)

SWEEP_SPEC = """
base = "paper"
[parameters]
"conditions.nominal.offset" = {start = -0.05, stop = 0.05, num = NPOINTS}
seed = [0, 1]
[select]
conditions = ["nominal"]
experiments = ["pulse"]
"""

_MEMORY = r"""
import json, resource, sys, time
import numpy as np
from nnbc.scenario import spec as scenario
from nnbc.sim.simulate import run_long
scn = scenario.default()
comp = scn.compensators[sys.argv[1]]
n = int(sys.argv[2])
f = lambda t: np.where((t % 4.0) < 2.0, 1.0, -1.0) * ((t % 2.0) > 0.5)
def hwm():
    # peak RSS of this process: VmHWM (Linux); ru_maxrss survives exec, so a child of a
    # large parent (the benchmark itself) would report the parent's peak
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
run_long(scn.plant, scn.lead, comp, f, 20000, decim=1000)  # load the kernels
base = hwm()
t0 = time.perf_counter()
r = run_long(scn.plant, scn.lead, comp, f, n, decim=1000)
dt = time.perf_counter() - t0
peak = hwm()
print(json.dumps({"steps": n, "seconds": dt, "rss_before_mb": base, "peak_rss_mb": peak,
                  "run_mb": peak - base, "diverged": bool(r.diverged),
                  "iae": r.metrics.get("iae")}))
"""


def bench_loops(scn, quick):
    names = list(scn.compensators)
    nn = [n for n in names if hasattr(scn.compensators[n], "tanh")]
    names += [f"{n}+libm" for n in nn]
    reps = 5 if quick else 15
    # round robin over the loops, so that the machine's load hits them all alike
    comps = {name: _loops.make_loop(scn, name) for name in names}
    steps = {name: 320_000 if name in ("constant-bias", "lead-integral") else 40_000
             for name in names}
    times = {name: [] for name in names}
    lane_names = [n for n in nn if scn.compensators[n].tanh == "fast"]
    ltimes = {(name, w): [] for name in lane_names for w in LANES}
    for _ in range(reps):
        for name in names:
            times[name] += _loops.time_kernel(scn, comps[name], steps[name], 1)
        for name, w in ltimes:
            ltimes[name, w] += _loops.time_lanes(scn, comps[name], steps[name], 1, w)
    rows = {}
    for name, ts in times.items():
        rows[name] = {"ns_per_step": statistics.median(ts) * 1e9,
                      "ns_per_step_min": min(ts) * 1e9, "repeats": reps,
                      "steps_per_repeat": steps[name]}
    for (name, w), ts in ltimes.items():
        lns = statistics.median(ts) * 1e9
        rows[name].setdefault("lanes", {})[str(w)] = {
            "ns_per_lane_step": lns, "ns_per_lane_step_min": min(ts) * 1e9,
            "ratio_single": rows[name]["ns_per_step"] / lns}
    unc = _loops.time_uncompiled(names, 300 if quick else 1000)
    for name, ts in unc.items():
        u = statistics.median(ts) * 1e9
        rows[name]["uncompiled_ns_per_step"] = u
        rows[name]["ratio_uncompiled"] = u / rows[name]["ns_per_step"]
    pc = statistics.median(_loops.time_python_control(scn, 300 if quick else 1000)) * 1e9
    rows["constant-bias"]["python_control_ns_per_step"] = pc
    rows["constant-bias"]["ratio_python_control"] = pc / rows["constant-bias"]["ns_per_step"]
    for r in rows.values():
        r["real_time_factor"] = 1e-4 / (r["ns_per_step"] * 1e-9)
    return rows


def bench_sweep(quick):
    from nnbc.studies import sweep

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "bench_sweep.toml"
        spec.write_text(SWEEP_SPEC.replace("NPOINTS", "4" if quick else "25"))
        sw = sweep.load_spec(spec)
        sweep.warm_up()
        for workers in (1, 2):
            # 1 worker in this process; 2 workers as processes (forked on Linux: they
            # would inherit this process's caches, so clear them for a fair start)
            from nnbc.model.lead import design_integral

            sweep._build_cached.cache_clear()
            design_integral.cache_clear()
            s = sweep.run_sweep(sw, Path(tmp) / f"w{workers}", workers=workers,
                                progress=False)
            out[f"workers_{workers}"] = {
                "runs": s["new_runs"], "seconds": s["seconds"],
                "runs_per_second": s["runs_per_second"],
                "steady_runs_per_second": s["steady_runs_per_second"]}
        a = (Path(tmp) / "w1" / "runs.csv").read_text()
        b = (Path(tmp) / "w2" / "runs.csv").read_text()
        out["same_rows"] = a == b
    w1, w2 = out["workers_1"], out["workers_2"]
    out["speedup"] = w2["runs_per_second"] / w1["runs_per_second"]
    out["speedup_steady"] = (w2["steady_runs_per_second"] / w1["steady_runs_per_second"]
                             if w1["steady_runs_per_second"] and w2["steady_runs_per_second"]
                             else None)
    return out


def bench_reproduce():
    env = dict(os.environ, PYTHONPATH=str(_loops.SRC))
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env["NUMBA_CACHE_DIR"] = str(Path(tmp) / "numba-cache")  # empty: a cold start
        for label in ("cold", "warm"):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "nnbc", "reproduce", "--quiet",
                            "--out", str(Path(tmp) / label)], env=env, check=True,
                           capture_output=True, timeout=3600)
            out[f"{label}_seconds"] = time.perf_counter() - t0
    return out


def bench_memory(names, steps):
    import json

    out = {}
    for name in names:
        # first a short run in its own process, so that the kernels are in the on-disk
        # cache: compiling them (LLVM) would add ~120 MB to the measured process's peak
        subprocess.run([sys.executable, "-c", _MEMORY, name, "20000"],
                       env=dict(os.environ, PYTHONPATH=str(_loops.SRC)),
                       capture_output=True, text=True, check=True, timeout=3600)
        p = subprocess.run([sys.executable, "-c", _MEMORY, name, str(steps)],
                           env=dict(os.environ, PYTHONPATH=str(_loops.SRC)),
                           capture_output=True, text=True, check=True, timeout=3600)
        out[name] = json.loads(p.stdout.strip().splitlines()[-1])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, smaller sweep, "
                    "a 6-minute instead of a 1-hour long run")
    ap.add_argument("--skip", default="", help="comma list of parts to skip: "
                    "loops,sweep,reproduce,memory,c")
    ap.add_argument("--out", default=str(HERE / "results.json"))
    args = ap.parse_args(argv)
    skip = set(filter(None, args.skip.split(",")))
    from nnbc.scenario import spec as scenario

    scn = scenario.default()
    res = {"machine": _loops.machine(), "quick": args.quick}
    if "loops" not in skip:
        res["loops"] = bench_loops(scn, args.quick)
    if "sweep" not in skip:
        res["sweep"] = bench_sweep(args.quick)
    if "reproduce" not in skip:
        res["reproduce"] = bench_reproduce()
    if "memory" not in skip:
        steps = 3_600_000 if args.quick else 36_000_000
        res["long_run"] = bench_memory(["lead-integral", "nn-tracking"], steps)
    if "c" not in skip:
        import shutil

        import bench_c

        if shutil.which(os.environ.get("CC") or "cc"):
            res["c_step"] = bench_c.measure(steps=200_000 if args.quick else 2_000_000,
                                            repeats=3 if args.quick else 5)
        else:
            print("part c skipped: no C compiler (apt-get install gcc)")
    res["self_peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print_table(res)
    _loops.write_json(Path(args.out), res)
    print(f"\nwritten {args.out}")
    return 0


def print_table(res):
    if "loops" in res:
        print(f"{'loop':24s} {'ns/step':>9s} {'min':>8s} {'real-time x':>12s} "
              f"{'x uncompiled':>13s} {'x python-control':>17s}")
        for name, r in res["loops"].items():
            pc = r.get("ratio_python_control")
            print(f"{name:24s} {r['ns_per_step']:9.1f} {r['ns_per_step_min']:8.1f} "
                  f"{r['real_time_factor']:12.0f} {r.get('ratio_uncompiled', float('nan')):13.0f} "
                  f"{(f'{pc:.0f}' if pc else '-'):>17s}")
        lanes = {k: r["lanes"] for k, r in res["loops"].items() if "lanes" in r}
        if lanes:
            print(f"\n{'lanes (runs together)':24s} {'lanes':>5s} {'ns/lane-step':>12s} "
                  f"{'min':>8s} {'x single run':>13s}")
            for name, by_w in lanes.items():
                for w, r in by_w.items():
                    print(f"{name:24s} {w:>5s} {r['ns_per_lane_step']:12.1f} "
                          f"{r['ns_per_lane_step_min']:8.1f} {r['ratio_single']:13.2f}")
    if "sweep" in res:
        s = res["sweep"]
        print(f"\nsweep: 1 worker {s['workers_1']['runs_per_second']:.2f} runs/s, "
              f"2 workers {s['workers_2']['runs_per_second']:.2f} runs/s "
              f"(x{s['speedup']:.2f}; steady state x{s['speedup_steady'] or float('nan'):.2f}; "
              f"same rows: {s['same_rows']})")
    if "reproduce" in res:
        r = res["reproduce"]
        print(f"nnbc reproduce: cold {r['cold_seconds']:.1f} s, warm {r['warm_seconds']:.1f} s")
    if "c_step" in res:
        print("\nexported C controller step (host) next to the numba closed loop:")
        import bench_c

        bench_c.print_rows(res["c_step"])
    if "long_run" in res:
        for name, m in res["long_run"].items():
            print(f"long run {name}: {m['steps']:,} steps in {m['seconds']:.1f} s, peak RSS "
                  f"{m['peak_rss_mb']:.0f} MB ({m['rss_before_mb']:.0f} MB before the run, "
                  f"+{m['run_mb']:.1f} MB for it)")


if __name__ == "__main__":
    sys.exit(main())
