"""FMI 2.0 co-simulation packaging: modelDescription.xml, the C interface, the build and
the ``.fmu`` archive.

An FMU here is described by an :class:`FmuSpec`: its Real variables (inputs, outputs,
parameters), the generated model C file implementing the small interface of
``c/nnbc_fmi2.c`` (``nnbc_fmu_model_init / _check / _step / _outputs``), and the other
generated sources.  :func:`build_fmu` writes the archive: ``modelDescription.xml``, the
sources (a source FMU: every file needed to compile it, listed in ``<SourceFiles>``;
``c/nnbc_fmu_data.h`` is the instance data the FMI 2.0 and 3.0 wrappers share),
the FMI 2.0 headers with their licence, and the shared library for this platform
(``binaries/linux64/<modelIdentifier>.so``) compiled with ``-ffp-contract=off`` and
without fast-math, so its double arithmetic is that of nnbc's kernels.
"""

from __future__ import annotations

import hashlib
import platform
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from xml.etree import ElementTree as ET

from nnbc.errors import NnbcError
from nnbc.export._cc import find_cc
from nnbc.export.fmu.plant_c import c_comment, c_double

__all__ = ["Variable", "FmuSpec", "build_fmu", "model_description", "platform_folder",
           "CFLAGS", "FMI_HEADERS", "FMI_VERSIONS"]

#: Compiler flags of the binary: ISO C99, no contraction of a*b+c into a fused
#: multiply-add, no fast-math (IEEE double semantics, as numba's kernels).
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-fno-fast-math",
          "-fvisibility=hidden", "-Wall", "-Wextra")
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
_WRAPPER = "nnbc_fmi2.c"
_DATA = "nnbc_fmu_data.h"
_KINDS = {
    # kind: (causality, variability, initial, C enum)
    "output": ("output", "continuous", "calculated", "NNBC_VAR_OUTPUT"),
    "input": ("input", "continuous", None, "NNBC_VAR_INPUT"),
    "tunable": ("parameter", "tunable", "exact", "NNBC_VAR_TUNABLE"),
    "fixed": ("parameter", "fixed", "exact", "NNBC_VAR_FIXED"),
    "constant": ("local", "constant", "exact", "NNBC_VAR_CONSTANT"),
}


@dataclass(frozen=True)
class Variable:
    """One Real variable of an FMU (its value reference is its position).

    Parameters
    ----------
    name : str
        C-identifier-like name (``u``, ``y``, ``a``).
    kind : str
        ``"input"``, ``"output"``, ``"tunable"`` (parameter settable between steps),
        ``"fixed"`` (parameter settable until initialisation ends) or ``"constant"``.
    start : float
        Start value (for an output: its value before the first step, informative).
    description : str
    unit : str, optional
        Unit name (declared in ``<UnitDefinitions>``); ``None`` for none.
    """

    name: str
    kind: str
    start: float
    description: str
    unit: str | None = None

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"variable {self.name}: unknown kind {self.kind!r}")


@dataclass(frozen=True)
class FmuSpec:
    """Everything :func:`build_fmu` needs for one FMU.

    Parameters
    ----------
    identifier : str
        ``modelIdentifier``: a C identifier, the name of the shared library.
    model_name, description : str
    variables : tuple of Variable
        Value reference ``i`` is ``variables[i]``.
    model_h : str
        C declarations inserted in ``nnbc_fmu_model.h``: the includes and the
        ``nnbc_fmu_model_t`` struct.
    model_c : str
        C definitions of ``nnbc_fmu_model_init``, ``_check``, ``_step``, ``_outputs``.
    sources : dict of str to str
        Other generated files (file name to text), e.g. ``nnbc_plant.c``.
    feedthrough : dict of str to tuple of str
        Output name to the inputs it depends on directly (the same sample); an output
        not listed depends on none (its value comes from the state only).
    ts : float
        The fixed sample time [s] (the communication step must be a multiple of it).
    stop_time : float
        ``<DefaultExperiment stopTime>``.
    documentation : dict of str to str
        Files for the archive's ``documentation/`` folder.
    """

    identifier: str
    model_name: str
    description: str
    variables: tuple
    model_h: str
    model_c: str
    sources: dict = field(default_factory=dict)
    feedthrough: dict = field(default_factory=dict)
    ts: float = 1e-4
    stop_time: float = 1.0
    documentation: dict = field(default_factory=dict)

    def index(self, name: str) -> int:
        """1-based ``ScalarVariable`` index of ``name`` (as in ``<ModelStructure>``)."""
        for i, v in enumerate(self.variables):
            if v.name == name:
                return i + 1
        raise KeyError(name)


def platform_folder() -> str:
    """The FMI 2.0 binaries folder of this machine (``linux64``, ``darwin64``, ``win64``)."""
    system = platform.system()
    bits = "64" if platform.architecture()[0] == "64bit" else "32"
    name = {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(system)
    if name is None:
        raise NnbcError(f"export-fmu: no FMI platform name for {system}")
    return name + bits


def _shared_suffix() -> str:
    return {"Linux": ".so", "Darwin": ".dylib", "Windows": ".dll"}[platform.system()]


# ------------------------------------------------------------------ C model header
def _model_header(spec: FmuSpec, guid: str) -> str:
    n = len(spec.variables)
    lines = [
        "/* nnbc_fmu_model.h: variables and model interface of the FMU "
        f"'{c_comment(spec.model_name)}'"
        " (generated by nnbc). */",
        "#ifndef NNBC_FMU_MODEL_H",
        "#define NNBC_FMU_MODEL_H",
        "",
        spec.model_h.rstrip(),
        "",
        f"#define NNBC_FMU_NR {n}",
        f"#define NNBC_FMU_TS {c_double(spec.ts)}",
        f'#define NNBC_FMU_GUID "{guid}"',
        "",
        "enum { NNBC_VAR_OUTPUT, NNBC_VAR_INPUT, NNBC_VAR_TUNABLE, NNBC_VAR_FIXED,"
        " NNBC_VAR_CONSTANT };",
        "",
        "/* value references */",
    ]
    for i, v in enumerate(spec.variables):
        lines.append(f"#define VR_{v.name.upper()} {i} /* {v.kind}: {c_comment(v.description)} */")
    lines += [
        "",
        "extern const int nnbc_fmu_var_kind[NNBC_FMU_NR];",
        "extern const double nnbc_fmu_var_start[NNBC_FMU_NR];",
        "extern const char *const nnbc_fmu_var_name[NNBC_FMU_NR];",
        "",
        "/* state from the variables (zero history); called at instantiation and when",
        "   initialisation ends */",
        "void nnbc_fmu_model_init(nnbc_fmu_model_t *m, const double *r);",
        "/* NULL if the inputs and parameters r are admissible, else why not */",
        "const char *nnbc_fmu_model_check(const double *r);",
        "/* one sample Ts with the inputs held: NNBC_STEP_OK, or _WARNING (the step is",
        "   done; *msg says what happened) or _ERROR (the FMU stops; *msg says why) */",
        "enum { NNBC_STEP_OK, NNBC_STEP_WARNING, NNBC_STEP_ERROR };",
        "int nnbc_fmu_model_step(nnbc_fmu_model_t *m, double *r, const char **msg);",
        "/* the outputs of the current sample into r */",
        "void nnbc_fmu_model_outputs(const nnbc_fmu_model_t *m, double *r);",
        "",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def _model_source(spec: FmuSpec) -> str:
    kinds = ", ".join(_KINDS[v.kind][3] for v in spec.variables)
    starts = ", ".join(c_double(v.start) for v in spec.variables)
    names = ", ".join(f'"{v.name}"' for v in spec.variables)
    return "\n".join([
        f"/* nnbc_fmu_model.c: the model of the FMU '{c_comment(spec.model_name)}' "
        "(generated by nnbc). */",
        "#include <math.h>",
        "#include <stddef.h>",
        '#include "nnbc_fmu_model.h"',
        "",
        f"const int nnbc_fmu_var_kind[NNBC_FMU_NR] = {{{kinds}}};",
        f"const double nnbc_fmu_var_start[NNBC_FMU_NR] = {{{starts}}};",
        f"const char *const nnbc_fmu_var_name[NNBC_FMU_NR] = {{{names}}};",
        "",
        spec.model_c.strip(),
        "",
    ])


# --------------------------------------------------------------- modelDescription
def units_and_experiment(root, spec: FmuSpec, units) -> None:
    """The ``UnitDefinitions`` (``units``; none if empty) and ``DefaultExperiment``
    elements of a model description (the same in FMI 2.0 and 3.0)."""
    if units:
        ud = ET.SubElement(root, "UnitDefinitions")
        for u in sorted(units):
            unit = ET.SubElement(ud, "Unit", {"name": u})
            if u == "s":
                ET.SubElement(unit, "BaseUnit", {"s": "1"})
    ET.SubElement(root, "DefaultExperiment", {
        "startTime": "0.0", "stopTime": repr(float(spec.stop_time)),
        "stepSize": repr(float(spec.ts)),
    })


def model_description(spec: FmuSpec, guid: str, source_files) -> str:
    """The text of ``modelDescription.xml`` (FMI 2.0, co-simulation).

    Parameters
    ----------
    spec : FmuSpec
    guid : str
    source_files : sequence of str
        The ``.c`` files to list in ``<SourceFiles>`` (relative to ``sources/``).
    """
    from nnbc import __version__

    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": spec.model_name,
        "guid": guid,
        "description": spec.description,
        "generationTool": f"nnbc {__version__}",
        "variableNamingConvention": "flat",
        "numberOfEventIndicators": "0",
    })
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": spec.identifier,
        "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "false",
        "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "false",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false",
    })
    sf = ET.SubElement(cs, "SourceFiles")
    for name in source_files:
        ET.SubElement(sf, "File", {"name": name})
    units_and_experiment(root, spec, {v.unit for v in spec.variables if v.unit})
    mv = ET.SubElement(root, "ModelVariables")
    for i, v in enumerate(spec.variables):
        causality, variability, initial, _ = _KINDS[v.kind]
        attrs = {"name": v.name, "valueReference": str(i), "description": v.description,
                 "causality": causality, "variability": variability}
        if initial:
            attrs["initial"] = initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        real = {}
        if v.unit:
            real["unit"] = v.unit
        if v.kind != "output":
            real["start"] = repr(float(v.start))
        ET.SubElement(sv, "Real", real)
    ms = ET.SubElement(root, "ModelStructure")
    outs = [v for v in spec.variables if v.kind == "output"]
    o = ET.SubElement(ms, "Outputs")
    for v in outs:
        deps = " ".join(str(spec.index(n)) for n in spec.feedthrough.get(v.name, ()))
        ET.SubElement(o, "Unknown", {"index": str(spec.index(v.name)), "dependencies": deps})
    iu = ET.SubElement(ms, "InitialUnknowns")
    for v in outs:
        # initial value: from the zero state, the inputs it feeds through and the
        # parameters (conservatively: all of them)
        known = list(spec.feedthrough.get(v.name, ()))
        known += [p.name for p in spec.variables if p.kind in ("tunable", "fixed")]
        deps = " ".join(str(spec.index(n)) for n in sorted(set(known), key=spec.index))
        ET.SubElement(iu, "Unknown", {"index": str(spec.index(v.name)), "dependencies": deps})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


# ------------------------------------------------------------------------- build
def _compile(cc: str, srcdir: Path, c_files, out: Path) -> None:
    cmd = [cc, *CFLAGS, "-shared", "-I", str(srcdir), "-o", str(out),
           *(str(srcdir / f) for f in c_files), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        msg = " ".join((proc.stderr or proc.stdout).split())[:400]
        raise NnbcError(f"--cc: the C compiler failed ({' '.join(cmd[:1])}): {msg}")


def _guid(spec: FmuSpec, files: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name].encode() + b"\0")
    h.update(repr([(v.name, v.kind, v.start, v.unit) for v in spec.variables]).encode())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"


def _zip_entry(zf: zipfile.ZipFile, name: str, data: bytes) -> None:
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o644 & 0xFFFF) << 16
    zf.writestr(info, data)


FMI_VERSIONS = ("2.0", "3.0")


def build_fmu(spec: FmuSpec, path, binary: bool = True, cc: str | None = None,
              fmi_version: str = "2.0") -> dict:
    """Write the FMU ``path`` for ``spec``.

    Parameters
    ----------
    spec : FmuSpec
    path : str or Path
        The ``.fmu`` file, written atomically (nothing is written if the build fails).
    binary : bool
        Compile the shared library for this platform (default); ``False`` gives a
        source-only FMU.
    cc : str, optional
        C compiler (default ``$CC`` or ``cc``).
    fmi_version : {"2.0", "3.0"}
        FMI version of the archive (default 2.0).

    Returns
    -------
    dict
        ``guid``, ``files`` (the archive's member names), ``binary`` (member name of the
        library or ``None``), ``cflags``, ``fmi_version``.
    """
    from nnbc.io import atomic_path

    if fmi_version not in FMI_VERSIONS:
        raise NnbcError(f"--fmi-version: 2.0 or 3.0, got {fmi_version!r}")
    v3 = fmi_version == "3.0"
    pkg = resources.files("nnbc.export.fmu") / "c"
    files = dict(spec.sources)
    files["nnbc_fmu_model.c"] = _model_source(spec)
    files[_DATA] = (pkg / _DATA).read_text(encoding="utf-8")  # both wrappers' instance data
    if v3:
        from nnbc.export.fmu import fmi3

        wrapper = (pkg / "nnbc_fmi3.c").read_text(encoding="utf-8")
        files["nnbc_fmi3.c"] = wrapper + fmi3.fmi3_stubs(wrapper)
        headers = fmi3.FMI3_HEADERS
    else:
        files[_WRAPPER] = (pkg / _WRAPPER).read_text(encoding="utf-8")
        headers = FMI_HEADERS
    for h in headers:
        files[h] = (pkg / h).read_text(encoding="utf-8")
    guid = _guid(spec, files)
    files["nnbc_fmu_model.h"] = _model_header(spec, guid)
    c_files = sorted(f for f in files if f.endswith(".c"))
    if v3:
        md = fmi3.model_description3(spec, guid)
        files["buildDescription.xml"] = fmi3.build_description(spec.identifier, c_files)
        folder = fmi3.platform_tuple()
    else:
        md = model_description(spec, guid, c_files)
        folder = None
    licence = (pkg / "LICENSE-FMI.txt").read_text(encoding="utf-8")
    members = {"modelDescription.xml": md.encode("utf-8")}
    for name in sorted(files):
        members[f"sources/{name}"] = files[name].encode("utf-8")
    members["documentation/licenses/LICENSE-FMI.txt"] = licence.encode("utf-8")
    for name, text in sorted(spec.documentation.items()):
        if text:
            members[f"documentation/{name}"] = text.encode("utf-8")
    lib_member = None
    if binary:
        compiler = find_cc(cc, "export a source-only FMU with --no-binary")
        with tempfile.TemporaryDirectory(prefix="nnbc-fmu-") as tmp:
            src = Path(tmp) / "sources"
            src.mkdir()
            for name, text in files.items():
                (src / name).write_text(text, encoding="utf-8")
            lib = Path(tmp) / (spec.identifier + _shared_suffix())
            _compile(compiler, src, c_files, lib)
            lib_member = f"binaries/{folder or platform_folder()}/{lib.name}"
            members[lib_member] = lib.read_bytes()
    path = Path(path)
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w") as zf:
            for name, data in members.items():
                _zip_entry(zf, name, data)
    return {"guid": guid, "files": sorted(members), "binary": lib_member,
            "cflags": " ".join(CFLAGS), "fmi_version": fmi_version}
