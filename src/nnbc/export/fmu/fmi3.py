"""FMI 3.0 co-simulation packaging: the parts that differ from FMI 2.0.

The generated model (``nnbc_fmu_model.c/.h``) and the variables are those of
:mod:`nnbc.export.fmu.spec`; FMI 3.0 has its own C interface (``c/nnbc_fmi3.c`` plus
generated stubs of the functions of the other interface types), its own
modelDescription (``Float64`` variables, the independent variable ``time``,
``instantiationToken``, ``<Output valueReference>``), ``sources/buildDescription.xml``
instead of ``<SourceFiles>``, and the binaries folder ``binaries/x86_64-linux``.
"""

from __future__ import annotations

import platform
import re
from importlib import resources
from xml.etree import ElementTree as ET

from nnbc.export.fmu.spec import KINDS, units_and_experiment

__all__ = ["FMI3_HEADERS", "fmi3_stubs", "model_description3", "build_description",
           "platform_tuple"]

FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")

def platform_tuple() -> str:
    """The FMI 3.0 platform tuple of this machine (``x86_64-linux``, ...)."""
    machine = platform.machine().lower()
    arch = {"amd64": "x86_64", "x86_64": "x86_64", "arm64": "aarch64",
            "aarch64": "aarch64", "i386": "x86", "i686": "x86"}.get(machine, machine)
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "windows"}[platform.system()]
    return f"{arch}-{system}"


def fmi3_stubs(implemented_source: str | None = None) -> str:
    """C definitions returning ``fmi3Error`` for every function of ``fmi3FunctionTypes.h``
    not defined in ``nnbc_fmi3.c`` (model exchange, scheduled execution, the data types
    other than Float64, clocks, derivatives), so that the library exports the whole
    FMI 3.0 interface."""
    pkg = resources.files("nnbc.export.fmu") / "c"
    header = (pkg / "fmi3FunctionTypes.h").read_text(encoding="utf-8")
    if implemented_source is None:
        implemented_source = (pkg / "nnbc_fmi3.c").read_text(encoding="utf-8")
    header = re.sub(r"/\*.*?\*/", "", header, flags=re.S)
    out = []
    for ret, name, params in re.findall(
            r"typedef\s+(\w+)\s+(fmi3\w+)TYPE\s*\((.*?)\);", header, flags=re.S):
        if re.search(rf"\b{name}\s*\(", implemented_source):
            continue
        if ret != "fmi3Status":  # pragma: no cover - every other kind is implemented
            raise RuntimeError(f"no stub for {ret} {name}")
        plist = [" ".join(p.split()) for p in params.split(",")]
        if plist == ["void"]:
            plist = []
        names = [re.sub(r"\[\]$", "", p).split()[-1].lstrip("*") for p in plist]
        body = [f"    (void){n};" for n in names]
        first = names[0] if names else None
        if first == "instance":
            body.append(f'    return fail((nnbc_inst_t *)instance, "{name}", "not supported");')
        else:
            body.append("    return fmi3Error;")
        out.append(f"fmi3Status {name}({', '.join(plist) or 'void'})\n{{\n"
                   + "\n".join(body) + "\n}\n")
    return ("\n/* ------------------------------------------------------- not supported "
            "(generated) */\n" + "\n".join(out))


def model_description3(spec, token: str) -> str:
    """The text of an FMI 3.0 ``modelDescription.xml`` for ``spec`` (an ``FmuSpec``)."""
    from nnbc import __version__

    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0",
        "modelName": spec.model_name,
        "instantiationToken": token,
        "description": spec.description,
        "generationTool": f"nnbc {__version__}",
        "variableNamingConvention": "flat",
    })
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": spec.identifier,
        "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false",
        "canHandleVariableCommunicationStepSize": "false",
        "fixedInternalStepSize": repr(float(spec.ts)),
        "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false",
        "hasEventMode": "false",
    })
    # "s": the independent variable time is declared with its unit in FMI 3.0
    units_and_experiment(root, spec, {v.unit for v in spec.variables if v.unit} | {"s"})
    mv = ET.SubElement(root, "ModelVariables")
    n = len(spec.variables)
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(n),
                                  "causality": "independent", "variability": "continuous",
                                  "description": "simulation time", "unit": "s"})
    for i, v in enumerate(spec.variables):
        causality, _, initial, _ = KINDS[v.kind]
        attrs = {"name": v.name, "valueReference": str(i), "description": v.description,
                 "causality": causality, "variability": v.variability}
        if initial:
            attrs["initial"] = initial
        if v.unit:
            attrs["unit"] = v.unit
        if v.kind != "output":
            attrs["start"] = repr(float(v.start))
        ET.SubElement(mv, "Int32" if v.integer else "Float64", attrs)
    ms = ET.SubElement(root, "ModelStructure")
    vr = {v.name: i for i, v in enumerate(spec.variables)}
    outs = [v for v in spec.variables if v.kind == "output"]
    for v in outs:
        deps = " ".join(str(vr[d]) for d in spec.feedthrough.get(v.name, ()))
        ET.SubElement(ms, "Output", {"valueReference": str(vr[v.name]), "dependencies": deps})
    for v in outs:
        known = set(spec.feedthrough.get(v.name, ()))
        known |= {p.name for p in spec.variables if p.kind in ("tunable", "fixed")}
        deps = " ".join(str(vr[d]) for d in sorted(known, key=vr.get))
        ET.SubElement(ms, "InitialUnknown", {"valueReference": str(vr[v.name]),
                                             "dependencies": deps})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


def build_description(identifier: str, c_files) -> str:
    """``sources/buildDescription.xml``: one C99 build configuration."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    bc = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": identifier})
    fs = ET.SubElement(bc, "SourceFileSet", {"language": "C99"})
    for f in c_files:
        ET.SubElement(fs, "SourceFile", {"name": f})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"
