"""Generate a self-contained C99 library of one loop's controller: ``nnbc_ctrl.h``,
``nnbc_ctrl.c`` and a README (``nnbc export-c``).

The C of the compensator, the lead and the clip is translated from the compiled Python
stages in :mod:`nnbc.kernels` by :mod:`nnbc.export.translate` (the step of the kind,
e.g. ``zone.zone_step`` with its stages ``lowpass_z1`` .. ``projection_z6``, or
``nn.nn_step`` with ``nn._dot`` and ``fasttanh.tanh``; ``lead.lead_tustin``;
``sensor.clip_command``), in the same operation order; every generated function names
its stage and the first paragraph of its docstring.  What a kind needs besides its
stages is one declarative entry in :mod:`nnbc.export.kinds` (the names of its parameter
and state regions, its estimates).  The frame that no stage holds (state struct, init,
input checks, fault latch, degraded mode) is in the C templates of
``nnbc/export/templates``. The constants and the seeded initial weights are *not*
derived here: they are the compensator's
:meth:`~nnbc.compensators.base.Compensator.pack` output for the scenario's identified
plant, lead and sample time, with the weights drawn from the first generator of
:func:`nnbc.sim.simulate.rngs` (the same draw as ``nnbc run`` with that seed), written
as exact hexadecimal floating-point literals.

With ``real="double"`` the generated step performs the IEEE-754 operations of the Python
kernel one for one, so a build without contraction (``-ffp-contract=off``, no fast-math)
reproduces the kernel bit for bit; ``real="float"`` rounds every constant to binary32 and
computes in float throughout (for an FPU without double precision, Cortex-M4F).
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, is_dataclass

import numpy as np

from nnbc.compensators.base import Context
from nnbc.errors import InputError
from nnbc.fileio import to_json
from nnbc.kernels.codes import Fault
from nnbc.sim.simulate import rngs

REALS = ("double", "float")

#: Fault codes of the generated library: the kernels' :class:`~nnbc.kernels.codes.Fault`
#: (the one place the export reads them; ``NNBC_FAULT_<NAME>`` in C).
FAULTS = {f.name: int(f) for f in Fault}

#: Default physical range of the inputs: this multiple of the largest |ref| of the
#: scenario's experiments (``--input-range-factor``).
DEFAULT_INPUT_RANGE_FACTOR = 10.0


class ExportError(InputError):
    """A controller that cannot be exported: ``source`` is the option (``--compensator``,
    ``--seed``, ``--real``) and the message says why."""


@dataclass(frozen=True)
class Packed:
    """What the generator bakes in: the loop's constants and the compensator's packed
    parameter and initial state arrays (``Compensator.pack``)."""

    name: str
    kind: int
    p: np.ndarray
    s: np.ndarray
    lead: tuple          # (b0, b1, a1), nnbc.model.lead.Lead.discrete
    ts: float
    u_limits: tuple      # (lo, hi), +-inf where none
    null_bias: float     # identified zone centre: the degraded-mode bias
    seed: int
    options: dict
    input_limit: float = math.inf     # |ref|, |y_meas| beyond it latch a fault
    input_range_factor: float = DEFAULT_INPUT_RANGE_FACTOR


def reference_range(scenario) -> float:
    """The largest ``|ref|`` of the scenario's experiments (at the plant's sample time;
    1 if it has none)."""
    top = 0.0
    for exp in scenario.experiments.values():
        _, ref = exp.reference(scenario.plant.ts)
        if len(ref):
            top = max(top, float(np.max(np.abs(ref))))
    return top if top > 0.0 and math.isfinite(top) else 1.0


def pack_controller(scenario, compensator_name: str, seed: int = 0,
                    input_range_factor: float = DEFAULT_INPUT_RANGE_FACTOR) -> Packed:
    """The constants of one loop of ``scenario`` with its compensator
    ``compensator_name``, as :class:`nnbc.sim.simulate.Loop` builds them for a run with
    ``seed`` (identified plant, lead, ``pack`` with the seed's first generator), and the
    physical range of the inputs (``input_range_factor`` times
    :func:`reference_range`).

    Raises
    ------
    ExportError
        If the compensator is not in the scenario or cannot be exported.
    """
    if compensator_name not in scenario.compensators:
        raise ExportError(f"{compensator_name!r} is not a compensator of "
                          f"scenario {scenario.name!r} (there: "
                          f"{', '.join(scenario.compensators)})", source="--compensator")
    comp = scenario.compensators[compensator_name]
    if comp.not_exportable:
        raise ExportError(f"{compensator_name} cannot be exported: "
                          f"{comp.not_exportable}", source="--compensator")
    from nnbc.export.kinds import KINDS

    if comp.kind not in KINDS:
        raise ExportError(f"{compensator_name}: no C generator for kind {comp.kind}",
                          source="--compensator")
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise ExportError(f"must be a non-negative integer, got {seed!r}", source="--seed")
    f = input_range_factor
    if isinstance(f, bool) or not isinstance(f, (int, float)) or not (1.0 <= f < 1e6):
        raise ExportError(f"must be a number in [1, 1e6), got {f!r}",
                          source="--input-range-factor")
    plant, lead = scenario.plant, scenario.lead
    rng_comp, _ = rngs(int(seed))
    p, s = comp.pack(Context(plant=plant, lead=lead, ts=plant.ts), rng_comp)
    (b0, b1), (_, a1) = lead.discrete(plant.ts)
    lo, hi = ((-math.inf, math.inf) if scenario.u_limits is None
              else (float(scenario.u_limits[0]), float(scenario.u_limits[1])))
    opts = asdict(comp) if is_dataclass(comp) else {}
    return Packed(name=compensator_name, kind=int(comp.kind),
                  p=np.ascontiguousarray(p, dtype=np.float64),
                  s=np.ascontiguousarray(s, dtype=np.float64),
                  lead=(float(b0), float(b1), float(a1)), ts=float(plant.ts),
                  u_limits=(lo, hi), null_bias=float(plant.null_bias), seed=int(seed),
                  options=opts, input_limit=float(f) * reference_range(scenario),
                  input_range_factor=float(f))


# ---------------------------------------------------------------- literals
def _round(v: float, real: str) -> float:
    return float(np.float32(v)) if real == "float" else float(v)


def lit(v: float, real: str) -> str:
    """An exact C literal of ``v`` (rounded to binary32 for ``float``): hexadecimal
    floating point, so no decimal conversion is involved."""
    v = _round(v, real)
    if not math.isfinite(v):
        raise ExportError(f"constant {v!r} is not finite")
    s = v.hex() + ("f" if real == "float" else "")
    return f"({s})" if s.startswith("-") else s


def _dec(v: float, real: str) -> str:
    v = _round(v, real)
    return repr(float(np.float32(v))) if real == "float" else repr(v)


_DEC_LIT = re.compile(r"(?<![\w.])(\d+\.\d+)(?![\w.])")


def _floatify(code: str) -> str:
    """Suffix the decimal literals of the template's code with ``f`` (float builds)."""
    return _DEC_LIT.sub(r"\1f", code)


def _define(name: str, v: float, what: str, real: str) -> str:
    return f"#define {name} {lit(v, real)} /* {_dec(v, real)}: {_c_comment(what)} */"


def _table(name: str, values, what: str, real: str) -> str:
    vals = [lit(x, real) for x in np.asarray(values, dtype=np.float64)]
    body = ",\n".join("    " + ", ".join(vals[i:i + 3]) for i in range(0, len(vals), 3))
    return (f"/* {_c_comment(what)} */\nstatic const nnbc_real {name}[{len(vals)}] = {{\n"
            f"{body}\n}};")


def _c_comment(text) -> str:
    return " ".join(str(text).replace("*/", "* /").replace("/*", "/ *").split())


# ---------------------------------------------------------------- templates
def template(name: str) -> str:
    """The text of the C template ``name`` (package data, ``nnbc/export/templates``)."""
    from importlib.resources import files

    return (files("nnbc.export") / "templates" / name).read_text(encoding="utf-8")


_MARK = re.compile(r"^.*/\*@(\w+)@\*/.*$", re.M)


def fill(text: str, values: dict) -> str:
    """``text`` with every line holding a marker ``/*@NAME@*/`` replaced by
    ``values[NAME]`` and every ``@NAME@`` inside a comment by its value."""
    def line(m):
        key = m.group(1)
        if key not in values:
            raise KeyError(f"template marker {key} has no value")
        return values[key]

    out = _MARK.sub(line, text)
    return re.sub(r"@(\w+)@", lambda m: str(values[m.group(1)]) if m.group(1) in values
                  else m.group(0), out)


# ---------------------------------------------------------------- translation
def _fault_names() -> dict:
    """The kernels' fault codes and their C spelling (from :data:`FAULTS`)."""
    return {f"Fault.{k}": f"NNBC_FAULT_{k}" for k in FAULTS}


@dataclass
class _Translated:
    stages: str
    constants: list
    tables: list
    init: list
    fields: list
    accessors_h: str
    accessors_c: str
    flops: dict
    libm: list
    faults: list
    extra: dict
    entry: object
    state_reals: int


def _translate(pk: Packed, real: str) -> _Translated:
    from nnbc.export.kinds import KINDS, NN_FIELD_DOCS
    from nnbc.export.translate import (
        ArrayMap,
        RecordMap,
        Region,
        TranslateError,
        Translator,
        Unavailable,
    )
    from nnbc.kernels import lead as klead
    from nnbc.kernels import sensor as ksensor

    entry = KINDS[pk.kind]
    tr = Translator(real, known_ints=_fault_names(), generic=entry.generic)
    pregs = entry.params(pk.p)
    sregs = entry.state(pk.p, pk.s)
    P = ArrayMap("p", "const", pregs, pk.p)
    S = ArrayMap("s", "state", sregs)
    D = ArrayMap("diag", "state", [Region("diag", 0, 2, scalar=False)])
    edges = Unavailable("the true dead-zone edges of the sample (simulation only: not "
                        "available on an actuator)")
    bind = {"p": P, "s": S, "diag": D, "a": edges, "b": edges}
    rec = None
    if entry.settings is not None:
        rec = RecordMap("nn", entry.settings(pk.p), _ALIASES, NN_FIELD_DOCS)
        bind["nn"] = rec
    import inspect

    from nnbc.export.translate import _pyfunc
    pnames = list(inspect.signature(_pyfunc(entry.step)).parameters)
    bind = {k: v for k, v in bind.items() if k in pnames}
    try:
        lead = tr.translate(klead.lead_tustin, {})
        comp = tr.translate(entry.step, bind)
        lo, hi = pk.u_limits
        clip = (tr.translate(ksensor.clip_command, {})
                if (math.isfinite(lo) or math.isfinite(hi)) else None)
    except TranslateError as exc:
        raise ExportError(f"{pk.name} cannot be exported: {exc}",
                          source="--compensator") from None
    if comp.ret != ("real", "int"):
        raise ExportError(f"{pk.name}: the step {comp.stage} does not return "
                          "(u, fault)", source="--compensator")
    # estimate accessors
    env = {"p": P, "s": S, "diag": D}
    if rec is not None:
        env["nn"] = rec
    acc_h, acc_c = [], []
    for name, what, expr in entry.estimates:
        code = tr.expression(vars(entry.module), expr, env)
        acc_h.append(f"/* {_c_comment(what)} */\n"
                     f"nnbc_real nnbc_ctrl_{name}(const nnbc_ctrl_state *s);")
        acc_c.append(f"/* {_c_comment(what)}: {_c_comment(expr)} */\n"
                     f"nnbc_real nnbc_ctrl_{name}(const nnbc_ctrl_state *s)\n{{\n"
                     + ("" if "s->" in code else "    (void)s;\n")
                     + f"    return {code};\n}}\n")
    # constants: named parameters (pack()), record fields, module constants
    consts = []
    for name, (v, what) in tr.constants.items():
        consts.append(_define(name, v, what or name, real))
    tables = [_table(name, vals, what, real) for name, (vals, what) in tr.tables.items()]
    # initial state, field by field from pack()'s state array
    init, fields, need_j = [], [], False
    n_reals = 0
    for r in sorted(sregs, key=lambda r: r.start):
        vals = pk.s[r.start:r.start + r.size]
        n_reals += r.size
        if r.scalar:
            fields.append(f"    nnbc_real {r.name}; /* {_c_comment(r.what)} */")
            init.append(f"    s->{r.name} = {lit(vals[0], real)};")
            continue
        fields.append(f"    nnbc_real {r.name}[{r.size}]; /* {_c_comment(r.what)} */")
        need_j = True
        if np.all(vals == vals[0]):
            init.append(f"    for (j = 0; j < {r.size}; ++j) {{\n"
                        f"        s->{r.name}[j] = {lit(vals[0], real)};\n    }}")
        else:
            tname = f"NNBC_{r.name.upper()}_INIT"
            tables.append(_table(tname, vals, f"initial {r.what}", real))
            init.append(f"    for (j = 0; j < {r.size}; ++j) {{\n"
                        f"        s->{r.name}[j] = {tname}[j];\n    }}")
    if need_j:
        init.insert(0, "    int j;")
    flops = {"error + lead": 1 + lead.flops, "compensator": comp.flops}
    if clip is not None:
        flops["clip"] = clip.flops
    flops["total"] = sum(flops.values())
    faults = sorted({f for f in re.findall(r"NNBC_FAULT_(\w+)", tr.source()) if f != "NONE"}
                    | {"COMMAND", "POSITION"}, key=FAULTS.get)
    stages = tr.source()
    stages += (f"\n#define NNBC_LEAD_STEP {lead.name} /* the lead of the frame, "
               f"{lead.stage} */\n"
               f"#define NNBC_COMP_STEP {comp.name} /* the compensator step of this "
               f"export, {comp.stage} */\n")
    extra = entry.describe(pk.p) if entry.describe else {}
    return _Translated(stages=stages, constants=consts, tables=tables, init=init,
                       fields=fields, accessors_h="\n".join(acc_h) + "\n",
                       accessors_c="\n".join(acc_c), flops=flops,
                       libm=sorted(tr.libm), faults=faults, extra=extra, entry=entry,
                       state_reals=n_reals)


_ALIASES = {"de_alpha": "DALPHA", "w_bound": "WMAX", "de_weight": "DEW"}


def flops_per_step(pk: Packed) -> dict:
    """Floating-point operations (+ - * / sqrt and libm calls; not comparisons, abs,
    negation, nor products of two constants, which the compiler folds) of one controller
    step, counted by the translator on the generated code: per stage called, loops times
    their trip count, the larger branch of every run-time ``if`` (an upper bound: the
    fault and projection branches are counted as taken).  ``tanh`` of the libm counts as
    one."""
    return _translate(pk, "double").flops


# ---------------------------------------------------------------- generation
def generate(scenario, compensator_name: str, real: str = "double", seed: int = 0,
             input_range_factor: float = DEFAULT_INPUT_RANGE_FACTOR) -> dict:
    """The C library of one loop of ``scenario`` with ``compensator_name``.

    Parameters
    ----------
    scenario : nnbc.scenario.spec.Scenario
        The plant (identified model), lead and command limits come from it, the
        compensator and its options from ``scenario.compensators[compensator_name]``.
    compensator_name : str
        One of the scenario's compensators (not ``oracle-inverse``).
    real : {"double", "float"}
        The scalar type of the generated code.
    seed : int
        Seeds the initial weights (the draw of a run with this seed).
    input_range_factor : float
        The physical range of the inputs: ``|ref|`` and ``|y_meas|`` up to this multiple
        of the largest ``|ref|`` of the scenario's experiments; beyond it the step
        latches ``NNBC_FAULT_POSITION``.

    Returns
    -------
    dict
        ``{file name: text}``: ``nnbc_ctrl.h``, ``nnbc_ctrl.c``, ``README.md`` and
        ``nnbc_export.json`` (what was exported, for ``nnbc verify-c``).
    """
    if real not in REALS:
        raise ExportError(f"'double' or 'float', got {real!r}", source="--real")
    pk = pack_controller(scenario, compensator_name, seed, input_range_factor)
    return generate_packed(pk, real, scenario_info={"name": scenario.name,
                                                   "source": scenario.source,
                                                   "doc": scenario.doc})


def generate_packed(pk: Packed, real: str, scenario_info: dict | None = None) -> dict:
    """:func:`generate` from :func:`pack_controller`'s output."""
    t = _translate(pk, real)
    b0, b1, a1 = pk.lead
    frame = [_define("NNBC_LEAD_B0", b0, "lead numerator b0 (Tustin), Lead.discrete", real),
             _define("NNBC_LEAD_B1", b1, "lead numerator b1 (Tustin), Lead.discrete", real),
             _define("NNBC_LEAD_A1", a1, "lead denominator a1 (Tustin), Lead.discrete",
                     real),
             _define("NNBC_FALLBACK_BIAS", pk.null_bias,
                     "identified zone centre: the degraded-mode bias after a fault", real),
             _define("NNBC_REF_LIMIT", pk.input_limit,
                     f"physical range of ref: {pk.input_range_factor:g} x the largest "
                     "|ref| of the scenario's experiments", real),
             _define("NNBC_Y_LIMIT", pk.input_limit,
                     f"physical range of y_meas: {pk.input_range_factor:g} x the largest "
                     "|ref| of the scenario's experiments", real)]
    lo, hi = pk.u_limits
    clip_c = "    /* no command limits in the scenario (plant.u_min/u_max): no clip */"
    if math.isfinite(lo) or math.isfinite(hi):
        for name, v, what in (("NNBC_U_MIN", lo, "command lower limit (plant.u_min)"),
                              ("NNBC_U_MAX", hi, "command upper limit (plant.u_max)")):
            if math.isfinite(v):
                frame.append(_define(name, v, what, real))
            else:
                frame.append(f"#define {name} ({'-' if v < 0 else ''}HUGE_VAL"
                             f"{'F' if real == 'float' else ''}) /* {what}: none */")
        clip_c = ("    /* loop step 4: the command limits, nnbc.kernels.sensor.clip_command "
                  "*/\n    u = nnbc_sensor_clip_command(u, NNBC_U_MIN, NNBC_U_MAX);")
    is_float = real == "float"
    fabs_name = "fabsf" if is_float else "fabs"
    frame.append(f"#define NNBC_FABS(x) {fabs_name}(x) /* abs() of the kernels (an inline "
                 "builtin) */")
    title = f"{pk.name}, seed {pk.seed}, {real}"
    api_h = api_c = ""
    if t.entry.api:
        api_h = template(t.entry.api[0]) + "\n"
        api_c = "\n" + template(t.entry.api[1])
    libm = t.libm
    faults_h = "\n".join(f"#define NNBC_FAULT_{k} {v}" for k, v in FAULTS.items())
    extra = t.extra
    header = fill(template("nnbc_ctrl.h.in"), {
        "TITLE": title, "REAL": f"typedef {real} nnbc_real;",
        "TS": f"#define NNBC_CTRL_TS {pk.ts!r}{'f' if is_float else ''}",
        "FAULTS": faults_h, "STATE_FIELDS": "\n".join(t.fields),
        "DIAG": f"{t.entry.diag[0]}, {t.entry.diag[1]}",
        "ACCESSORS": t.accessors_h, "API": api_h})
    code = fill(template("nnbc_ctrl.c.in"), {
        "TITLE": title, "LIBM": ", ".join(libm) if libm else "none",
        "CONSTANTS": "\n".join(frame + t.constants + t.tables),
        "STAGES": "\x00STAGES\x00", "INIT": "\n".join(t.init), "CLIP": clip_c,
        "ACCESSORS": t.accessors_c, "API": api_c})
    if is_float:  # the template's literals (the translated ones carry their suffix)
        code = _floatify(code)
    code = code.replace("\x00STAGES\x00", t.stages)
    sbytes = state_bytes(t.state_reals, real)
    info = {
        "format": "nnbc-export-c/1",
        "scenario": scenario_info or {},
        "compensator": pk.name,
        "kind": pk.kind,
        "options": pk.options,
        "seed": pk.seed,
        "real": real,
        "ts": pk.ts,
        "u_limits": [None if not math.isfinite(v) else v for v in pk.u_limits],
        "input_limit": pk.input_limit,
        "input_range_factor": pk.input_range_factor,
        "libm": libm,
        "flops_per_step": t.flops,
        "state_bytes": sbytes,
        "stages": [f.stage for f in _stage_list(t)],
        **extra,
    }
    est = [(n, w, None) for n, w, _ in t.entry.estimates]
    readme = _readme(pk, real, est, t.entry.diag, scenario_info or {}, extra, libm,
                     t.flops, sbytes, t.faults)
    return {"nnbc_ctrl.h": header, "nnbc_ctrl.c": code, "README.md": readme,
            "nnbc_export.json": to_json(info, indent=2, default=str) + "\n"}


def _stage_list(t):
    return [type("S", (), {"stage": s})() for s in
            dict.fromkeys(re.findall(r"^/\* (nnbc\.kernels\.[\w.]+)", t.stages, re.M))]


def state_bytes(n_reals: int, real: str) -> int:
    """``sizeof(nnbc_ctrl_state)`` for an ABI with natural alignment and 4-byte ``int``
    (x86-64, AArch32 EABI: Cortex-M): ``n_reals`` compensator fields and the frame's
    (``lead_z``, ``diag[2]``, ``r``, ``u``, ``fault``)."""
    rs = 8 if real == "double" else 4
    off = rs * (1 + n_reals + 2 + 1 + 1) + 4
    return (off + rs - 1) // rs * rs


#: What each fault code means, for the export's README.
FAULT_TEXT = {"COMMAND": "non-finite command",
              "POSITION": "ref or y_meas non-finite or beyond the physical range (input)",
              "WEIGHTS": "weight norm beyond the bound", "STATE": "non-finite compensator state"}


def _api_names(pk) -> list:
    from nnbc.export.kinds import KINDS

    return [template(f) for f in KINDS[pk.kind].api]


def _readme(pk, real, est, diag_names, scn, extra, libm, flops, state_note,
            faults) -> str:
    acc = "\n".join(f"- `nnbc_real nnbc_ctrl_{name}(const nnbc_ctrl_state *s)`: {what}"
                    for name, what, _ in est)
    lo, hi = pk.u_limits
    lim = ("none (the scenario sets no plant.u_min/u_max)"
           if not (math.isfinite(lo) or math.isfinite(hi)) else f"[{lo:g}, {hi:g}]")
    float_note = ("With `float`, `nnbc verify-c` compares the metrics with the band the "
                  "double kernel spans\nwhen the measured position carries binary32's "
                  "rounding (docs/embedded.md, \"Targets\").\n" if real == "float" else "")
    nn = ""
    if extra:
        nn = (f"\nNN: law {extra['law']}, n1 = {extra['n1']}, n2 = {extra['n2']}, tanh: "
              f"{extra['tanh']} (`small`: every pre-activation is below 0.625 for these "
              "seeded weights, so only the rational branch of nnbc.kernels.fasttanh runs, "
              "the same bits).\n")
    fl = "\n".join(f"| {k} | {v} |" for k, v in flops.items())
    warm = ("\n- `int nnbc_ctrl_init_estimates(nnbc_ctrl_state *s, nnbc_real edge_lo, "
            "nnbc_real edge_hi)`:\n  a warm start. `nnbc_ctrl_init`, then the learned "
            "zone starts from `edge_lo`, `edge_hi`\n  (e.g. read with the accessors above "
            "and saved in non-volatile memory before\n  power-down, so the null bias "
            "learned in one flight is not learned again in the next);\n  the same as "
            "nn-zone's options `a_init`, `b_init` in nnbc. Returns 0, or -1 (and leaves the"
            "\n  plain init) if the values are not finite, not ordered or outside the "
            "projection\n  set (the identified edges -+ span, width >= wmin): a corrupted "
            "store cannot start it\n  outside what it could learn."
            if any("init_estimates" in a for a in _api_names(pk)) else "")
    fault_list = ", ".join(f"{FAULTS[f]} ({FAULT_TEXT[f]})" for f in faults)
    libm_note = ("" if not libm else
                 " (newlib's `tanh` also links `expm1` and may set `errno`, the C "
                 "library's one writable global; its run time depends on the argument)")
    units = ("the plant's output units\n  (LVDT units: the identified model's output, "
             "docs/model.md)")
    return f"""# nnbc controller export: {pk.name}, seed {pk.seed}, {real}

Generated by `nnbc export-c` from scenario `{scn.get('name', '?')}`
(`{scn.get('source', '?')}`). Do not edit the C: regenerate it.

## Interface (`nnbc_ctrl.h`)

```c
nnbc_ctrl_state st;                    /* static storage; no heap anywhere */
nnbc_ctrl_init(&st);                   /* seeded initial weights, zero states */
u = nnbc_ctrl_step(&st, ref, y_meas);  /* once per sample */
```

- `typedef {real} nnbc_real;` every argument, state and constant is `{real}`.
- `size_t nnbc_ctrl_state_size(void)`: `sizeof(nnbc_ctrl_state)`, the whole state:
  {state_note} bytes on x86-64 and Cortex-M (natural alignment, 4-byte `int`; other ABIs
  may pad differently: the function tells).
- `nnbc_real nnbc_ctrl_step(nnbc_ctrl_state *s, nnbc_real ref, nnbc_real y_meas)`:
  `ref` the position reference, `y_meas` the measured (LVDT) position of this sample,
  both in {units};
  returns the EHSV command `u` in the model's command units (the valve input of the
  identified model, whose null bias, the zone centre, is {pk.null_bias:.6g}). Scale the
  ADC reading and the DAC value to these units as the identification data were.
  Order (docs/model.md, nnbc.kernels.loop.closed_loop): `e = ref - y_meas`; lead
  `r`; compensator `u`; clip to the command limits ({lim}).
- `int nnbc_ctrl_fault(const nnbc_ctrl_state *s)`: 0, or the first fault; this
  controller can latch {fault_list}.
  The Python simulation stops a run at a fault; the C step instead latches the code and,
  until `nnbc_ctrl_init` is called again, returns the degraded-mode command
  `r + {pk.null_bias:.6g}`: the constant-bias law at the identified zone centre, with
  the lead still running, so the loop stays closed (the bias itself, and the lead
  restarted from rest, if `r` overflows). An input outside its physical range (fault 2:
  `|ref| > {pk.input_limit:.6g}` or `|y_meas| > {pk.input_limit:.6g}`, NaN or +-inf; the
  range is `NNBC_REF_LIMIT`, `NNBC_Y_LIMIT`, {pk.input_range_factor:g} times the largest
  `|ref|` of the scenario's experiments, `nnbc export-c --input-range-factor`) is
  checked before anything is updated: that sample returns the degraded-mode command on
  the last valid `r`, and the next valid samples run the degraded mode. The application
  decides what a fault means (e.g. switch to the backup channel, or re-initialise after a
  sensor glitch, which discards what was learned).
- `nnbc_real nnbc_ctrl_compensation(const nnbc_ctrl_state *s)`: `u - r` of the last
  sample before the clip (the simulation's diagnostic `{diag_names[0]}`).
{acc}{warm}

## Sample time and calling from an interrupt

The constants are designed for Ts = {pk.ts:g} s ({1 / pk.ts:g} Hz): call
`nnbc_ctrl_step` exactly once per sample, e.g. from the timer interrupt that follows the
position ADC conversion, and write the returned command to the valve DAC:

```c
static nnbc_ctrl_state ctrl;           /* nnbc_ctrl_init(&ctrl) at start-up */
void TIMER_IRQHandler(void) {{
    nnbc_real y = lvdt_read();         /* this sample's measured position */
    dac_write(nnbc_ctrl_step(&ctrl, reference(), y));
}}
```

Call `nnbc_ctrl_init` before the first step: a state that has not been through it is
not the initial state (zeroed static storage gives other commands, without a fault).
Reading the estimates or the fault from a lower-priority context: copy them with the
interrupt masked (each accessor reads the state the ISR writes). The state can be
copied (`memcpy`) and the copy continues exactly, within one build; its layout is the
compiler's, so it is no storage format across builds or firmware versions.

The step has no loops whose length depends on data, no heap, no recursion and no
global mutable state (the state is the caller's struct; the tables are `static const`),
so its execution time is bounded; it is reentrant for distinct states.
libm functions it calls: {', '.join(libm) if libm else 'none'}{libm_note}.
**No floating-point contraction, no fast-math**: `nnbc_ctrl.c` switches contraction
off itself (`#pragma STDC FP_CONTRACT OFF` for clang and ISO compilers, `#pragma GCC
optimize ("fp-contract=off")` for GCC, which contracts by default and ignores the STDC
pragma), so a default build, also with `-ffp-contract=fast` on GCC, is bit-identical to
nnbc's compiled kernel in `double` (`nnbc verify-c`); clang's `-ffp-contract=fast`
overrides every pragma: do not pass it. Never build with `-ffast-math`.
{float_note}{nn}
## Where the code comes from

The compensator step, the lead and the clip in `nnbc_ctrl.c` are translated from the
Python stages of nnbc's compiled kernels (`nnbc.export.translate`), one `static inline`
function per stage, each headed by the stage's module, name and docstring, with the
kernel's operations in the kernel's order (every binary operation parenthesised as
Python parses it). The frame around them (state init, input checks, fault latch,
degraded mode) is a C template of nnbc (`nnbc/export/templates`).

## What the numbers are

Every constant in `nnbc_ctrl.c` is the compensator's `pack()` output for the scenario's
identified plant, its lead design and Ts (`nnbc.sim.simulate.Loop` builds the same
arrays for `nnbc run`), with the random initial weights drawn for seed {pk.seed}, as an
exact hexadecimal literal followed by its decimal value.  Options of the compensator:

```
{to_json(pk.options, default=str)}
```

Floating-point operations per step (+ - * / sqrt and libm calls, counted by the
translator on the generated code: loops times their trip count, the larger branch of
each run-time `if`, so an upper bound; comparisons, |x| and negation not counted):

| stage | flops |
|---|---|
{fl}
"""


def write_export(files: dict, out_dir, command: str = "nnbc export-c") -> list:
    """Write the generated files into ``out_dir`` as one output transaction
    (:class:`nnbc.fileio.OutputTransaction`: built in a temporary sibling folder with a
    ``manifest.json`` recording ``command``, swapped in whole; a folder nnbc did not write
    is refused); returns the paths of the files."""
    from pathlib import Path

    from nnbc.fileio import OutputTransaction, atomic_write_text

    out = Path(out_dir)
    with OutputTransaction(out, command) as tx:
        for name, text in files.items():
            atomic_write_text(tx.path / name, text)
    return [out / name for name in files]
