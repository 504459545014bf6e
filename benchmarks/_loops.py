"""Shared helpers of the benchmarks: time one closed loop in the compiled kernel."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
try:  # PYTHONPATH=src, or an installed nnbc
    import nnbc  # noqa: F401
except ImportError:
    sys.path.insert(0, str(SRC))


def paper_reference(n: int, ts: float = 1e-4) -> np.ndarray:
    """A pulse train with a small sine on top, the paper's amplitude: every loop leaves
    and re-enters the dead zone."""
    t = np.arange(n) * ts
    return (np.where((t % 4.0) < 2.0, 1.0, -1.0) * ((t % 2.0) > 0.5)
            + 0.05 * np.sin(2 * np.pi * 0.7 * t))


def time_kernel(scn, comp, n: int, repeats: int, decim: int = 1000) -> list[float]:
    """Seconds per step of the compiled single-run loop (``Loop.advance``: one call of
    ``kernels.loop.closed_loop`` over ``n`` samples) for each repeat (fresh state each)."""
    from nnbc.sim.loop import Loop

    ref = paper_reference(n, scn.plant.ts)
    a0, b0 = scn.plant.edges
    a, b = np.full(n, a0), np.full(n, b0)
    noise, hold = np.zeros(n), np.zeros(n, dtype=np.bool_)
    Loop(scn.plant, scn.lead, comp, 100, decim=decim).advance(
        0, ref[:100], a[:100], b[:100], noise[:100], hold[:100])  # load / compile
    out = []
    for _ in range(repeats):
        lp = Loop(scn.plant, scn.lead, comp, n, decim=decim)
        t0 = time.perf_counter()
        lp.advance(0, ref, a, b, noise, hold)
        dt = time.perf_counter() - t0
        if lp.fault:
            raise RuntimeError(f"{comp.name}: the benchmark run diverged at sample {lp.k_stop}")
        out.append(dt / n)
    return out


def time_lanes(scn, comp, n: int, repeats: int, lanes: int = 20,
               decim: int = 1000) -> list[float]:
    """Seconds per lane-step of ``kernels.lanes.closed_loop_lanes`` (``lanes`` seeds of
    one NN loop advanced together) for each repeat (fresh state each)."""
    from nnbc.sim.lanes import Lanes
    from nnbc.sim.loop import Loop

    ref = paper_reference(n, scn.plant.ts)
    a0, b0 = scn.plant.edges
    a, b = np.full(n, a0), np.full(n, b0)
    hold = np.zeros(n, dtype=np.bool_)
    noise = np.zeros((n, lanes))

    def fresh(m):
        return Lanes([Loop(scn.plant, scn.lead, comp, m, seed=s, decim=decim)
                      for s in range(lanes)])

    fresh(100).advance(0, ref[:100], a[:100], b[:100], noise[:100], hold[:100])  # load
    out = []
    for _ in range(repeats):
        ln = fresh(n)
        t0 = time.perf_counter()
        ln.advance(0, ref, a, b, noise, hold)
        dt = time.perf_counter() - t0
        if np.any(ln.fault):
            raise RuntimeError(f"{comp.name}: a lane of the benchmark run diverged")
        out.append(dt / (n * lanes))
    return out


_UNCOMPILED = r"""
import json, sys
sys.path.insert(0, sys.argv[3])
sys.path.insert(0, sys.argv[4])
import _loops
from nnbc.scenario import spec as scenario
scn = scenario.default()
out = {}
for name in sys.argv[1].split(","):
    comp = _loops.make_loop(scn, name)
    out[name] = _loops.time_kernel(scn, comp, int(sys.argv[2]), 3)
print(json.dumps(out))
"""


def make_loop(scn, name: str):
    """The compensator of loop ``name``: a scenario compensator, or ``NAME+libm`` for an
    NN compensator with ``tanh = "libm"`` (the C library's tanh; the default is "fast")."""
    import dataclasses

    base, _, variant = name.partition("+")
    comp = scn.compensators[base]
    if variant == "libm":
        comp = dataclasses.replace(comp, tanh="libm")
    return comp


def time_uncompiled(names, n: int) -> dict:
    """Seconds per step of the same kernel in plain Python (NUMBA_DISABLE_JIT=1), per
    loop name (one subprocess)."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    p = subprocess.run([sys.executable, "-c", _UNCOMPILED, ",".join(names), str(n), str(SRC),
                        str(Path(__file__).parent)], env=env, capture_output=True,
                       text=True, check=True, timeout=3600)
    return json.loads(p.stdout.strip().splitlines()[-1])


def time_python_control(scn, n: int, repeats: int = 1) -> list[float]:
    """Seconds per step of the classical loop built from python-control blocks."""
    from nnbc.model.pyctrl import python_control_loop

    ref = paper_reference(n, scn.plant.ts)
    # import python-control and build its objects once outside the timing (nnbc imports
    # it lazily, so the first call would include the import)
    python_control_loop(scn.plant, scn.lead, scn.plant.null_bias, ref[:20])
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        python_control_loop(scn.plant, scn.lead, scn.plant.null_bias, ref)
        out.append((time.perf_counter() - t0) / n)
    return out


def machine() -> dict:
    import platform

    import numba

    info = {"python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "cpus": os.cpu_count(), "platform": platform.platform()}
    try:
        info["cpu"] = next(line.split(":", 1)[1].strip()
                           for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    try:
        info["load_average"] = os.getloadavg()
    except OSError:
        pass
    return info


def write_json(path: Path, data: dict) -> None:
    from nnbc.fileio import atomic_write_text

    atomic_write_text(path, json.dumps(data, indent=2) + "\n")
