"""Software-in-the-loop verification of an exported controller (``nnbc verify-c DIR``).

The exported ``nnbc_ctrl.c`` is compiled with the host C compiler (no contraction, no
fast-math), loaded with :mod:`ctypes`, and closes the loop with nnbc's plant: per sample
the plant stages of :mod:`nnbc.kernels.plant` (``output_nl``, ``input_nl``,
``lin_step``, called from Python) and one call of ``nnbc_ctrl_step``.  The C controller
replaces the Python lead + compensator + clip; the plant, the reference and the true
dead-zone edges are those of :func:`nnbc.sim.simulate.simulate`, which gives the
reference run (the compiled Python kernel).  Per experiment the report lists
``max |u_C - u_py|`` over every logged sample, the first differing sample, and the
metrics side by side.
"""

from __future__ import annotations

import ctypes
import json
import math
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from nnbc.errors import NnbcError
from nnbc.export._cc import find_cc
from nnbc.kernels.loop import ACC_SIZE
from nnbc.kernels.plant import input_nl, lin_step, output_nl
from nnbc.sim.metrics import compute_metrics
from nnbc.sim.signals import make_reference, time_grid
from nnbc.sim.simulate import simulate

#: Host build flags of the verification (and the warning set the export must pass).
WARN_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
HOST_FLAGS = WARN_FLAGS + ["-O2", "-ffp-contract=off", "-fno-fast-math"]

#: Metrics compared between the float export and the Python kernel, and the bound.
FLOAT_METRICS = ("iae", "rms_error", "max_abs_error", "rms_command", "sse_mean")
FLOAT_REL_BOUND = 0.05


class VerifyError(NnbcError):
    """The export folder cannot be verified (missing files, a compile error, ...)."""


def build_shared(src_dir, build_dir, cc: str | None = None, flags=None) -> Path:
    """Compile ``src_dir/nnbc_ctrl.c`` into a shared library in ``build_dir`` with
    :data:`HOST_FLAGS` (any warning is an error); returns its path."""
    src_dir, build_dir = Path(src_dir), Path(build_dir)
    src = src_dir / "nnbc_ctrl.c"
    if not src.is_file() or not (src_dir / "nnbc_ctrl.h").is_file():
        raise VerifyError(f"{src_dir}: no nnbc_ctrl.c / nnbc_ctrl.h (run nnbc export-c)")
    build_dir.mkdir(parents=True, exist_ok=True)
    lib = build_dir / "libnnbc_ctrl.so"
    cmd = [find_cc(cc), *(flags or HOST_FLAGS), "-fPIC", "-shared", str(src), "-o",
           str(lib), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        msg = (res.stderr or res.stdout).strip().splitlines()
        raise VerifyError(f"{src}: does not compile cleanly with {' '.join(cmd[:1])}: "
                          f"{msg[0] if msg else res.returncode}")
    return lib


class CController:
    """The compiled controller, loaded with :mod:`ctypes`; one state buffer."""

    def __init__(self, lib_path, real: str = "double"):
        self.lib = ctypes.CDLL(str(lib_path))
        rt = ctypes.c_double if real == "double" else ctypes.c_float
        self.real = real
        L = self.lib
        L.nnbc_ctrl_state_size.restype = ctypes.c_size_t
        L.nnbc_ctrl_state_size.argtypes = []
        self.size = int(L.nnbc_ctrl_state_size())
        self.buf = ctypes.create_string_buffer(self.size + 16)
        # 16-byte alignment of the state (create_string_buffer is malloc-aligned)
        self.ptr = ctypes.c_void_p(ctypes.addressof(self.buf))
        L.nnbc_ctrl_init.argtypes = [ctypes.c_void_p]
        L.nnbc_ctrl_init.restype = None
        L.nnbc_ctrl_step.argtypes = [ctypes.c_void_p, rt, rt]
        L.nnbc_ctrl_step.restype = rt
        L.nnbc_ctrl_diag.argtypes = [ctypes.c_void_p, ctypes.c_int]
        L.nnbc_ctrl_diag.restype = rt
        L.nnbc_ctrl_fault.argtypes = [ctypes.c_void_p]
        L.nnbc_ctrl_fault.restype = ctypes.c_int
        self.init()

    def init(self):
        self.lib.nnbc_ctrl_init(self.ptr)

    def step(self, ref: float, y: float) -> float:
        return self.lib.nnbc_ctrl_step(self.ptr, ref, y)

    def diag(self, i: int) -> float:
        return self.lib.nnbc_ctrl_diag(self.ptr, i)

    def fault(self) -> int:
        return self.lib.nnbc_ctrl_fault(self.ptr)

    def estimate(self, name: str) -> float:
        """The export's estimate accessor ``nnbc_ctrl_<name>`` (e.g. ``null_bias``,
        ``edge_lo``, ``edge_hi``: the header lists those of the compensator) on the
        current state.

        Raises
        ------
        AttributeError
            If the export has no such accessor.
        """
        fn = getattr(self.lib, f"nnbc_ctrl_{name}")
        fn.argtypes = [ctypes.c_void_p]
        fn.restype = ctypes.c_double if self.real == "double" else ctypes.c_float
        return float(fn(self.ptr))


def run_loop(ctrl: CController, plant, ref, a, b):
    """Close the loop of ``ctrl`` with ``plant`` (:mod:`nnbc.kernels.plant` stages, sample
    by sample, in the order of :func:`nnbc.kernels.loop.closed_loop`): returns the logs
    ``y, u, d0, d1`` (float64) and ``(fault, k_stop)``; a fault or a non-finite position
    stops the run as in the kernel.  The sensor is ideal (``y_m = y``)."""
    pk = plant.pack()
    z = plant.initial_state()
    n = len(ref)
    y_log, u_log = np.empty(n), np.empty(n)
    d0, d1 = np.empty(n), np.empty(n)
    ok_kind, ik, ip, num, den = pk.out_kind, pk.in_kind, pk.in_par, pk.num, pk.den
    ok_par = pk.out_par
    ctrl.init()
    step, diag, fault = ctrl.step, ctrl.diag, ctrl.fault
    refl = ref.tolist()
    al, bl = np.asarray(a, dtype=float).tolist(), np.asarray(b, dtype=float).tolist()
    for k in range(n):
        y = output_nl(ok_kind, ok_par, z[0])          # loop step 1
        if not math.isfinite(y):
            return y_log, u_log, d0, d1, 2, k
        u = step(refl[k], y)                           # loop steps 2-4, in C
        f = fault()
        if f:
            return y_log, u_log, d0, d1, f, k
        w = input_nl(ik, ip, u, al[k], bl[k])          # loop step 5
        lin_step(num, den, z, w)
        y_log[k] = y
        u_log[k] = u
        d0[k] = diag(0)
        d1[k] = diag(1)
    return y_log, u_log, d0, d1, 0, n


def _metrics(t, ref, y, u, ts):
    e = ref - y
    acc = np.zeros(ACC_SIZE)
    acc[:] = [np.sum(np.abs(e)), np.sum(e * e), np.max(np.abs(e)), np.sum(u * u),
              np.sum(np.abs(np.diff(u))), u[-1], len(u)]
    return compute_metrics(t, ref, y, acc, ts)[0]


def _bits_equal(x, y) -> bool:
    return bool(np.array_equal(np.asarray(x).view(np.uint64), np.asarray(y).view(np.uint64)))


def compare_case(ctrl, scn, comp_name: str, seed: int, label: str, t, ref, edges,
                 real: str) -> dict:
    """One experiment: the Python kernel's run and the SIL run, compared."""
    plant, lead = scn.plant, scn.lead
    comp = scn.compensators[comp_name]
    t0 = time.perf_counter()
    py = simulate(plant, lead, comp, ref, edges=edges, seed=seed, u_limits=scn.u_limits)
    t_py = time.perf_counter() - t0
    a = np.broadcast_to(np.asarray(edges[0], dtype=float), ref.shape)
    b = np.broadcast_to(np.asarray(edges[1], dtype=float), ref.shape)
    t0 = time.perf_counter()
    y, u, d0, d1, fault, k = run_loop(ctrl, plant, ref, a, b)
    t_c = time.perf_counter() - t0
    m = min(k, len(py.u))
    du = np.abs(u[:m] - py.u[:m])
    diff = np.flatnonzero(u[:m].view(np.uint64) != py.u[:m].view(np.uint64))
    rec = {
        "experiment": label, "samples": int(len(ref)), "seed": int(seed),
        "python_fault": int(py.fault), "c_fault": int(fault), "c_samples": int(k),
        "max_abs_du": float(du.max()) if m else 0.0,
        "max_abs_dy": float(np.max(np.abs(y[:m] - py.y[:m]))) if m else 0.0,
        "first_diff_sample": int(diff[0]) if len(diff) else None,
        "bit_identical_u": bool(k == len(py.u) and not len(diff)),
        "bit_identical_y": bool(k == len(py.y) and _bits_equal(y[:m], py.y[:m])),
        "bit_identical_diag": bool(k == len(py.u) and _bits_equal(d0[:m], py.diag[:m, 0])
                                   and _bits_equal(d1[:m], py.diag[:m, 1])),
        "seconds_python": round(t_py, 3), "seconds_sil": round(t_c, 3),
    }
    if k == len(ref) and not py.fault:
        mc = _metrics(t, ref, y, u, plant.ts)
        mp = _metrics(t, ref, py.y, py.u, plant.ts)
        rec["metrics_c"] = mc
        rec["metrics_python"] = mp
        rel = {}
        for key in FLOAT_METRICS:
            x, yy = mc[key], mp[key]
            if x is None or yy is None or not (math.isfinite(x) and math.isfinite(yy)):
                rel[key] = None
            else:
                rel[key] = abs(x - yy) / max(abs(yy), 1e-300)
        rec["metrics_rel_diff"] = rel
    if real == "double":
        rec["pass"] = rec["bit_identical_u"] and rec["bit_identical_y"] \
            and rec["bit_identical_diag"] and fault == py.fault
    else:
        rel = rec.get("metrics_rel_diff")
        both_none = {k for k in FLOAT_METRICS if rel is not None and rel[k] is None
                     and rec["metrics_c"][k] is None and rec["metrics_python"][k] is None}
        if py.fault:  # the law diverges in double too: the float run must also stop
            rec["pass"] = bool(fault != 0)
            rec["note"] = (f"the Python kernel stops at sample {len(py.u)} (fault "
                           f"{py.fault}), the float C run at {k} (fault {fault})")
        else:
            rec["pass"] = bool(fault == 0 and rel is not None and all(
                v is not None and v <= FLOAT_REL_BOUND
                for k, v in rel.items() if k not in both_none))
    return rec


def read_info(export_dir) -> dict:
    """``nnbc_export.json`` of an export folder, checked."""
    info_path = Path(export_dir) / "nnbc_export.json"
    try:
        info = json.loads(info_path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise VerifyError(f"{info_path}: cannot read ({exc.strerror}); not an "
                          "nnbc export-c folder") from None
    except json.JSONDecodeError as exc:
        raise VerifyError(f"{info_path}: malformed JSON ({exc.msg})") from None
    if not isinstance(info, dict):
        raise VerifyError(f"{info_path}: expected a JSON object")
    for key in ("compensator", "seed", "real", "scenario"):
        if key not in info:
            raise VerifyError(f"{info_path}: {key}: missing")
    if info["real"] not in ("double", "float"):
        raise VerifyError(f"{info_path}: real: 'double' or 'float', got {info['real']!r}")
    return info


def cases(scn, long_seconds: float = 60.0, conditions=None):
    """``(label, t, ref, edges)``: every condition x experiment of the scenario whose
    inputs differ from the nominal plant only in the dead-zone edges (the SIL sensor is
    ideal), then a ``long_seconds`` repeated pulse train (period 8 s) at the first
    condition."""
    out, skipped = [], []
    names = list(scn.conditions) if conditions is None else list(conditions)
    for cname in names:
        cond = scn.conditions[cname]
        for ename, exp in scn.experiments.items():
            t, ref = exp.reference(scn.plant.ts)
            kw, _ = cond.inputs(scn.plant, t, scn.noise_std, scn.u_limits)
            other = {k: v for k, v in kw.items() if k not in ("edges", "u_limits")
                     and v is not None and not (np.isscalar(v) and v == 0)}
            if kw.get("u_limits") != scn.u_limits:
                other["u_limits"] = kw.get("u_limits")
            if other or scn.noise_std > 0:
                skipped.append(f"{cname}/{ename}: sensor or actuator model "
                               f"({', '.join(other) or 'noise'}) not in the SIL loop")
                continue
            out.append((f"{cname}/{ename}", t, ref, kw.get("edges") or cond.edges(scn.plant, t)))
    if long_seconds > 0:
        cname = names[0]
        t = time_grid(long_seconds, scn.plant.ts)
        ref = make_reference(t, "pulse", {"amplitude": 1.0, "period": 8.0})
        out.append((f"{cname}/pulse-train-{long_seconds:g}s", t, ref,
                    scn.conditions[cname].edges(scn.plant, t)))
    return out, skipped


def verify(export_dir, scenario, report=None, cc: str | None = None,
           long_seconds: float = 60.0, conditions=None, progress: bool = False,
           command: str = "nnbc verify-c") -> dict:
    """Verify the export in ``export_dir`` (software in the loop) against ``scenario``
    (the one it was generated from: ``nnbc verify-c`` rebuilds it from the document
    stored in ``nnbc_export.json``) and write the report (``report``: a path, default
    ``export_dir/verification.md``, and the same name with ``.json``).  A report in the
    export folder is written by :func:`write_into_export` (one output transaction of
    the folder, ``command`` in its manifest); elsewhere the two files are written
    atomically.

    Returns the report as a dict; ``report["pass"]`` says whether every experiment
    met the target (double: bit-identical ``u``, ``y`` and diagnostics in every logged
    sample; float: no fault and the metrics in :data:`FLOAT_METRICS` within
    :data:`FLOAT_REL_BOUND` of the Python kernel's)."""
    d = Path(export_dir)
    info = read_info(d)
    info_path = d / "nnbc_export.json"
    real, comp, seed = info["real"], info["compensator"], int(info["seed"])
    scn = scenario
    if comp not in scn.compensators:
        raise VerifyError(f"{info_path}: compensator: {comp!r} not in the scenario")
    if conditions is not None:
        for c in conditions:
            if c not in scn.conditions:
                raise VerifyError(f"--condition: {c!r} not a condition of the scenario")
    # is the export what this nnbc would generate? (stale exports are still verified)
    from nnbc.export.c import generate

    fresh = generate(scn, comp, real, seed)
    stale = [f for f in ("nnbc_ctrl.c", "nnbc_ctrl.h")
             if (d / f).read_text(encoding="utf-8") != fresh[f]]
    with tempfile.TemporaryDirectory(prefix="nnbc-sil-") as tmp:
        lib = build_shared(d, tmp, cc)
        ctrl = CController(lib, real)
        todo, skipped = cases(scn, long_seconds, conditions)
        recs = []
        for label, t, ref, edges in todo:
            if progress:
                print(f"  {label} ...", flush=True)
            recs.append(compare_case(ctrl, scn, comp, seed, label, t, ref, edges, real))
        state_size = ctrl.size
    rep = {"export": str(d), "compensator": comp, "seed": seed, "real": real,
           "scenario": {k: (info.get("scenario") or {}).get(k) for k in ("name", "source")},
           "compiler": find_cc(cc),
           "flags": HOST_FLAGS, "state_size_bytes": state_size,
           "stale_files": stale, "skipped": skipped, "experiments": recs,
           "pass": bool(recs) and all(r["pass"] for r in recs)}
    path = Path(report) if report else d / "verification.md"
    if path.parent.resolve() == d.resolve():
        write_into_export(rep, d, path.name, command)
    else:
        write_report(rep, path)
    return rep


def write_into_export(rep: dict, export_dir, name: str = "verification.md",
                      command: str = "nnbc verify-c") -> None:
    """The report ``name`` (and its ``.json``) in the export folder, as one output
    transaction of that folder (:class:`nnbc.io.OutputTransaction`, docs/outputs.md):
    the export's files (those in its ``manifest.json``; every entry of an export
    written without one) are carried into the new folder, the report is added, the
    manifest lists both and records ``command``; entries someone put there are carried
    over unlisted, as every transaction does.  An interrupt leaves the folder as it was:
    never the C sources of one export beside the report of another, nor a new ``.md``
    beside an old ``.json``."""
    from nnbc.io import MANIFEST, OutputTransaction

    d = Path(export_dir)
    try:
        man = json.loads((d / MANIFEST).read_text(encoding="utf-8"))
        listed = {k.split("/")[0] for k in man["files"]}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        listed = {p.name for p in d.iterdir()}  # no (readable) manifest: all of it
    # the carry happens at the commit and skips the names already written: the new report
    keep = sorted(listed - {MANIFEST})
    with OutputTransaction(d, command, keep=keep, flag="DIR") as tx:
        write_report(rep, tx.path / name)


def write_report(rep: dict, path) -> None:
    """The report as markdown (``path``) and JSON (same name, ``.json``)."""
    from nnbc.io import atomic_write_text

    path = Path(path)
    real = rep["real"]
    lines = [f"# SIL verification: {rep['compensator']}, seed {rep['seed']}, {real}", "",
             f"Export `{rep['export']}`, compiled with `{rep['compiler']} "
             f"{' '.join(rep['flags'])}`, state {rep['state_size_bytes']} bytes; the C "
             "controller closes the loop with nnbc's plant (nnbc.kernels.plant, per "
             "sample) and is compared with nnbc.sim.simulate.simulate (the compiled "
             "Python kernel).", ""]
    if real == "double":
        lines.append("Target: `u`, `y` and the diagnostics bit-identical in every logged "
                     "sample.")
    else:
        lines.append(f"Target (float): no fault; {', '.join(FLOAT_METRICS)} within "
                     f"{FLOAT_REL_BOUND:.0%} of the double-precision Python kernel.")
    lines += ["", f"**Result: {'PASS' if rep['pass'] else 'FAIL'}**", ""]
    if rep["stale_files"]:
        lines += [f"Note: {', '.join(rep['stale_files'])} differ from what this nnbc "
                  "generates for the same settings (edited or older export).", ""]
    lines += ["| experiment | samples | max abs(u_C - u_py) | max abs(y_C - y_py) | "
              "bit-identical u/y/diag | first diff | faults C/py | pass |",
              "|---|---|---|---|---|---|---|---|"]
    for r in rep["experiments"]:
        bi = "/".join("yes" if r[k] else "no"
                      for k in ("bit_identical_u", "bit_identical_y", "bit_identical_diag"))
        lines.append(f"| {r['experiment']} | {r['samples']} | {r['max_abs_du']:.3g} | "
                     f"{r['max_abs_dy']:.3g} | {bi} | {r['first_diff_sample']} | "
                     f"{r['c_fault']}/{r['python_fault']} | "
                     f"{'yes' if r['pass'] else 'NO'} |")
    lines += ["", "Metrics side by side (C / Python kernel):", "",
              "| experiment | " + " | ".join(FLOAT_METRICS) + " |",
              "|---|" + "---|" * len(FLOAT_METRICS)]
    for r in rep["experiments"]:
        if "metrics_c" not in r:
            continue
        cells = []
        for k in FLOAT_METRICS:
            a, b = r["metrics_c"][k], r["metrics_python"][k]
            cells.append("n/a" if a is None or b is None else f"{a:.6g} / {b:.6g}")
        lines.append(f"| {r['experiment']} | " + " | ".join(cells) + " |")
    notes = [f"- {r['experiment']}: {r['note']}" for r in rep["experiments"] if "note" in r]
    if notes:
        lines += ["", "Notes:", ""] + notes
    if rep["skipped"]:
        lines += ["", "Not covered:", ""] + [f"- {s}" for s in rep["skipped"]]
    atomic_write_text(path, "\n".join(lines) + "\n")
    atomic_write_text(path.with_suffix(".json"), json.dumps(rep, indent=2, default=str) + "\n")
