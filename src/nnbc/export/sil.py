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
from nnbc.kernels.sensor import hysteresis_play, measure
from nnbc.scenario.references import make_reference, time_grid
from nnbc.sim.driver import draw_noise
from nnbc.sim.loop import rngs
from nnbc.sim.metrics import compute_metrics
from nnbc.sim.simulate import simulate

#: Host build flags of the verification (and the warning set the export must pass).
WARN_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
HOST_FLAGS = WARN_FLAGS + ["-O2", "-ffp-contract=off", "-fno-fast-math"]

#: Metrics compared between the float export and the Python kernel, and the bound.
FLOAT_METRICS = ("iae", "rms_error", "max_abs_error", "rms_command", "sse_mean")
FLOAT_REL_BOUND = 0.05
#: The export's estimate accessors (``nnbc_ctrl_NAME``) and the metric of the same value.
ESTIMATES = (("null_bias", "null_bias_estimate"), ("edge_lo", "edge_lower_estimate"),
             ("edge_hi", "edge_upper_estimate"))
#: Runs of the double kernel under a binary32-sized measurement disturbance that give
#: the float criterion's reference band (docs/embedded.md, "Float").
FLOAT_BAND_DRAWS = 4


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


def run_loop(ctrl: CController, plant, ref, a, b, noise=None, hold=None,
             quant: float = 0.0, hysteresis: float = 0.0):
    """Close the loop of ``ctrl`` with ``plant`` (:mod:`nnbc.kernels.plant` and
    :mod:`nnbc.kernels.sensor` stages, sample by sample, in the order of
    :func:`nnbc.kernels.loop.closed_loop`): returns the logs ``y, u, d0, d1`` (float64)
    and ``(fault, k_stop)``; a fault or a non-finite position stops the run as in the
    kernel.

    The sensor and the valve are the kernel's: the measurement ``y + noise[k]``
    (quantised to ``quant``, held where ``hold`` is set: :func:`~nnbc.kernels.sensor.measure`)
    goes to the C step, and its command passes the valve hysteresis of width
    ``hysteresis`` (:func:`~nnbc.kernels.sensor.hysteresis_play`) before the dead zone.
    Defaults: an ideal sensor and no hysteresis."""
    pk = plant.pack()
    z = plant.initial_state()
    n = len(ref)
    y_log, u_log = np.empty(n), np.empty(n)
    d0, d1 = np.empty(n), np.empty(n)
    ok_kind, ik, ip, num, den = pk.out_kind, pk.in_kind, pk.in_par, pk.num, pk.den
    ok_par = pk.out_par
    noise = np.zeros(n) if noise is None else np.asarray(noise, dtype=float)
    hold = np.zeros(n, dtype=bool) if hold is None else np.asarray(hold, dtype=bool)
    quant, hysteresis = float(quant), float(hysteresis)
    ctrl.init()
    step, diag, fault = ctrl.step, ctrl.diag, ctrl.fault
    refl = ref.tolist()
    al, bl = np.asarray(a, dtype=float).tolist(), np.asarray(b, dtype=float).tolist()
    nl, hl = noise.tolist(), hold.tolist()
    last = play = math.nan
    for k in range(n):
        y = output_nl(ok_kind, ok_par, z[0])          # loop step 1
        if not math.isfinite(y):
            return y_log, u_log, d0, d1, 2, k
        ym = measure(y, nl[k], quant, hl[k], last)     # loop step 2
        last = ym
        u = step(refl[k], ym)                          # loop steps 2-4, in C
        f = fault()
        if f:
            return y_log, u_log, d0, d1, f, k
        uh = u                                         # loop step 5
        if hysteresis > 0.0:
            uh = play = hysteresis_play(u, play, hysteresis)
        w = input_nl(ik, ip, uh, al[k], bl[k])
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


def float_resolution(ref) -> float:
    """Half a binary32 ulp at the largest ``|ref|``: the largest rounding error a
    binary32 controller makes on a measured position in the reference's range."""
    top = float(np.max(np.abs(ref))) if len(ref) else 1.0
    return float(np.spacing(np.float32(top if top > 0 else 1.0))) / 2


def _run_inputs(inputs) -> dict:
    """A case's sensor and valve inputs (keys of :func:`nnbc.sim.simulate.simulate`)."""
    kw = {"noise_std": 0.0, "extra_noise": None, "hold": None, "quant": 0.0,
          "hysteresis": 0.0}
    kw.update({k: v for k, v in (inputs or {}).items() if k in kw})
    return kw


def _float_band(scn, comp, seed, t, ref, edges, kw, mp, draws):
    """The double kernel's metrics with the measured position disturbed by binary32's
    rounding: ``draws`` runs with a further uniform disturbance of +-
    :func:`float_resolution` (generators ``default_rng(j)``), plus the undisturbed run
    ``mp``.  Returns ``{metric: [lo, hi]}`` (None where no run has the metric) and the
    faults of the disturbed runs."""
    h = float_resolution(ref)
    vals = {k: [mp[k]] for k in FLOAT_METRICS}
    faults = []
    for j in range(draws):
        d = np.random.default_rng(j).uniform(-h, h, len(ref))
        extra = d if kw["extra_noise"] is None else kw["extra_noise"] + d
        r = simulate(scn.plant, scn.lead, comp, ref, edges=edges, seed=seed,
                     u_limits=scn.u_limits, **{**kw, "extra_noise": extra})
        faults.append(int(r.fault))
        if r.fault:
            continue
        m = _metrics(t, ref, r.y, r.u, scn.plant.ts)
        for k in FLOAT_METRICS:
            vals[k].append(m[k])
    band = {}
    for k, v in vals.items():
        v = [x for x in v if x is not None and math.isfinite(x)]
        band[k] = [min(v), max(v)] if v else None
    return band, faults, h


def _in_band(x, band) -> bool:
    """``x`` within ``band = [lo, hi]`` widened by :data:`FLOAT_REL_BOUND` of its larger
    magnitude on each side (a band of one value: within 5 % of it)."""
    lo, hi = band
    tol = FLOAT_REL_BOUND * max(abs(lo), abs(hi))
    return lo - tol <= x <= hi + tol


def compare_case(ctrl, scn, comp_name: str, seed: int, label: str, t, ref, edges,
                 real: str, inputs: dict | None = None,
                 band_draws: int = FLOAT_BAND_DRAWS) -> dict:
    """One experiment: the Python kernel's run and the SIL run, compared.

    ``inputs``: the case's sensor and valve inputs (``noise_std``, ``extra_noise``,
    ``hold``, ``quant``, ``hysteresis``; default an ideal sensor), applied to both runs;
    the noise is drawn from the seed's noise generator as in :func:`nnbc.sim.simulate`.
    For ``real == "float"`` the metrics are also compared with the double kernel's band
    under a binary32-sized measurement disturbance (``band_draws`` runs, docs/embedded.md)."""
    plant, lead = scn.plant, scn.lead
    comp = scn.compensators[comp_name]
    kw = _run_inputs(inputs)
    t0 = time.perf_counter()
    py = simulate(plant, lead, comp, ref, edges=edges, seed=seed, u_limits=scn.u_limits,
                  **kw)
    t_py = time.perf_counter() - t0
    a = np.broadcast_to(np.asarray(edges[0], dtype=float), ref.shape)
    b = np.broadcast_to(np.asarray(edges[1], dtype=float), ref.shape)
    noise = draw_noise(rngs(seed)[1], len(ref), kw["noise_std"], kw["extra_noise"])
    t0 = time.perf_counter()
    y, u, d0, d1, fault, k = run_loop(ctrl, plant, ref, a, b, noise, kw["hold"],
                                      kw["quant"], kw["hysteresis"])
    t_c = time.perf_counter() - t0
    m = min(k, len(py.u))
    du = np.abs(u[:m] - py.u[:m])
    diff = np.flatnonzero(u[:m].view(np.uint64) != py.u[:m].view(np.uint64))
    rec = {
        "experiment": label, "samples": int(len(ref)), "seed": int(seed),
        "sensor": {"noise_std": kw["noise_std"], "quant": kw["quant"],
                   "hysteresis": kw["hysteresis"],
                   "held_samples": int(np.count_nonzero(kw["hold"]))
                   if kw["hold"] is not None else 0,
                   "extra_noise": kw["extra_noise"] is not None},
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
    est = {}
    for acc, key in ESTIMATES:  # the learned estimates at the end, where the export has them
        try:
            c_val = ctrl.estimate(acc)
        except AttributeError:
            continue
        p_val = py.metrics.get(key)
        est[acc] = {"c": c_val, "python": p_val,
                    "abs_diff": None if p_val is None or k != len(ref) or py.fault
                    else abs(c_val - p_val)}
    if est:
        rec["estimates"] = est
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
        return rec
    if py.fault:  # the law diverges in double too: the float run must also stop
        rec["pass"] = rec["pass_strict"] = bool(fault != 0)
        rec["note"] = (f"the Python kernel stops at sample {len(py.u)} (fault "
                       f"{py.fault}), the float C run at {k} (fault {fault})")
        return rec
    rel = rec.get("metrics_rel_diff")
    if rel is None:  # the float run faulted where the double kernel does not
        rec["pass"] = rec["pass_strict"] = False
        return rec
    mc, mp = rec["metrics_c"], rec["metrics_python"]
    keys = [k for k in FLOAT_METRICS if not (mc[k] is None and mp[k] is None)]
    rec["pass_strict"] = bool(all(rel[k] is not None and rel[k] <= FLOAT_REL_BOUND
                                  for k in keys))
    band, faults, h = _float_band(scn, comp, seed, t, ref, edges, kw, mp, band_draws)
    rec["band"] = {"resolution": h, "draws": int(band_draws), "faults": faults,
                   "metrics": band}
    rec["metrics_in_band"] = {k: bool(mc[k] is not None and band[k] is not None
                                      and math.isfinite(mc[k]) and _in_band(mc[k], band[k]))
                              for k in keys}
    rec["pass"] = bool(all(rec["metrics_in_band"].values()))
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
    """``(label, t, ref, edges, inputs)``: every condition x experiment of the scenario
    (``inputs``: its sensor and valve inputs, see :func:`compare_case`), then a
    ``long_seconds`` repeated pulse train (period 8 s) at the first condition.  A
    condition with command limits of its own is skipped: the export bakes the
    scenario's."""
    out, skipped = [], []
    names = list(scn.conditions) if conditions is None else list(conditions)
    for cname in names:
        cond = scn.conditions[cname]
        for ename, exp in scn.experiments.items():
            t, ref = exp.reference(scn.plant.ts)
            kw = cond.inputs(scn.plant, t, scn.noise_std, scn.u_limits).kwargs()
            if kw.get("u_limits") != scn.u_limits:
                skipped.append(f"{cname}/{ename}: command limits {kw.get('u_limits')} "
                               f"differ from the export's {scn.u_limits}")
                continue
            out.append((f"{cname}/{ename}", t, ref,
                        kw.get("edges") or cond.edges(scn.plant, t), _run_inputs(kw)))
    if long_seconds > 0:
        from nnbc.scenario.budget import check_samples

        # the long run's logs, C and Python side, before any of them exists
        check_samples(long_seconds, scn.plant.ts, source="--long", key=None)
        cname = names[0]
        t = time_grid(long_seconds, scn.plant.ts)
        ref = make_reference(t, "pulse", {"amplitude": 1.0, "period": 8.0})
        kw = scn.conditions[cname].inputs(scn.plant, t, scn.noise_std, scn.u_limits).kwargs()
        label = f"{cname}/pulse-train-{long_seconds:g}s"
        if kw.get("u_limits") == scn.u_limits:
            out.append((label, t, ref,
                        kw.get("edges") or scn.conditions[cname].edges(scn.plant, t),
                        _run_inputs(kw)))
        else:  # listed like the experiments it shares the condition with
            skipped.append(f"{label}: command limits {kw.get('u_limits')} differ from the "
                           f"export's {scn.u_limits}")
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
    sample; float: no fault where the kernel has none, and each metric of
    :data:`FLOAT_METRICS` within :data:`FLOAT_REL_BOUND` of the band the double kernel
    spans under a binary32-sized measurement disturbance; ``report["pass_strict"]``:
    within :data:`FLOAT_REL_BOUND` of the undisturbed double run)."""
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
    todo, skipped = cases(scn, long_seconds, conditions)
    if not todo:
        raise VerifyError(
            f"{info_path}: scenario: no case to verify, every condition sets command "
            "limits of its own (u_min/u_max) and the export bakes the scenario's; put "
            "the limits in [plant] u_min/u_max of a scenario and export from it")
    with tempfile.TemporaryDirectory(prefix="nnbc-sil-") as tmp:
        lib = build_shared(d, tmp, cc)
        ctrl = CController(lib, real)
        recs = []
        for label, t, ref, edges, kw in todo:
            if progress:
                print(f"  {label} ...", flush=True)
            recs.append(compare_case(ctrl, scn, comp, seed, label, t, ref, edges, real,
                                     inputs=kw))
        state_size = ctrl.size
    rep = {"export": str(d), "compensator": comp, "seed": seed, "real": real,
           "scenario": {k: (info.get("scenario") or {}).get(k) for k in ("name", "source")},
           "compiler": find_cc(cc),
           "flags": HOST_FLAGS, "state_size_bytes": state_size,
           "stale_files": stale, "skipped": skipped, "experiments": recs,
           "pass": bool(recs) and all(r["pass"] for r in recs)}
    if real == "float":
        rep["pass_strict"] = bool(recs) and all(r["pass_strict"] for r in recs)
    path = Path(report) if report else d / "verification.md"
    if path.parent.resolve() == d.resolve():
        write_into_export(rep, d, path.name, command)
    else:
        write_report(rep, path)
    return rep


def write_into_export(rep: dict, export_dir, name: str = "verification.md",
                      command: str = "nnbc verify-c") -> None:
    """The report ``name`` (and its ``.json``) in the export folder, as one output
    transaction of that folder (:class:`nnbc.fileio.OutputTransaction`, docs/outputs.md):
    the export's files (those in its ``manifest.json``; every entry of an export
    written without one) are carried into the new folder, the report is added, the
    manifest lists both and records ``command``; entries someone put there are carried
    over unlisted, as every transaction does.  An interrupt leaves the folder as it was:
    never the C sources of one export beside the report of another, nor a new ``.md``
    beside an old ``.json``."""
    from nnbc.fileio import MANIFEST, OutputTransaction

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


def _g(x) -> str:
    return "n/a" if x is None else f"{x:.6g}"


def write_report(rep: dict, path) -> None:
    """The report as markdown (``path``) and JSON (same name, ``.json``)."""
    from nnbc.fileio import atomic_write_text, to_json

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
        lines.append(f"Target (float): no fault where the double kernel has none, and "
                     f"{', '.join(FLOAT_METRICS)} each within {FLOAT_REL_BOUND:.0%} of the "
                     "band the double-precision Python kernel spans when the measured "
                     "position is disturbed by binary32's rounding (the undisturbed run "
                     f"and {FLOAT_BAND_DRAWS} runs with a uniform disturbance of +- half "
                     "a binary32 ulp; docs/embedded.md). 'strict' is the plain "
                     f"{FLOAT_REL_BOUND:.0%} of the undisturbed run, reported alongside.")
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
    if real == "float":
        lines += ["", "Float: relative difference to the double kernel (strict) and the "
                  "double kernel's band under a binary32-sized measurement disturbance "
                  "(lo .. hi); 'in band' allows 5 % of the band's larger magnitude:", "",
                  "| experiment | metric | C | double | rel. diff | band | in band |",
                  "|---|---|---|---|---|---|---|"]
        for r in rep["experiments"]:
            if "band" not in r:
                continue
            for k, ok in r["metrics_in_band"].items():
                bd = r["band"]["metrics"][k]
                rel = r["metrics_rel_diff"][k]
                lines.append(
                    f"| {r['experiment']} | {k} | {_g(r['metrics_c'][k])} | "
                    f"{_g(r['metrics_python'][k])} | "
                    f"{'n/a' if rel is None else f'{100 * rel:.2f} %'} | "
                    f"{'n/a' if bd is None else f'{bd[0]:.6g} .. {bd[1]:.6g}'} | "
                    f"{'yes' if ok else 'NO'} |")
        lines += ["", f"Strict {FLOAT_REL_BOUND:.0%} of the undisturbed double run on "
                  f"every metric: {'yes' if rep['pass_strict'] else 'no'}."]
    if any("estimates" in r for r in rep["experiments"]):
        names = [a for a, _ in ESTIMATES
                 if any(a in r.get("estimates", {}) for r in rep["experiments"])]
        lines += ["", "Learned estimates at the end of each run (C / Python kernel, abs. "
                  "difference):", "", "| experiment | " + " | ".join(names) + " |",
                  "|---|" + "---|" * len(names)]
        for r in rep["experiments"]:
            e = r.get("estimates", {})
            cells = []
            for a in names:
                v = e.get(a)
                if v is None:
                    cells.append("n/a")
                    continue
                d = "n/a" if v["abs_diff"] is None else f"{v['abs_diff']:.2g}"
                cells.append(f"{v['c']:.6g} / {_g(v['python'])} ({d})")
            lines.append(f"| {r['experiment']} | " + " | ".join(cells) + " |")
    notes = [f"- {r['experiment']}: {r['note']}" for r in rep["experiments"] if "note" in r]
    if notes:
        lines += ["", "Notes:", ""] + notes
    if rep["skipped"]:
        lines += ["", "Not covered:", ""] + [f"- {s}" for s in rep["skipped"]]
    atomic_write_text(path, "\n".join(lines) + "\n")
    atomic_write_text(path.with_suffix(".json"), to_json(rep, indent=2, default=str) + "\n")
