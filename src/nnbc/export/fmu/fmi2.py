"""FMI 2.0 co-simulation: the parts of the archive that are FMI 2.0's own.

``modelDescription.xml`` (:func:`model_description`: ``ScalarVariable``/``Real``,
``<SourceFiles>``, ``<ModelStructure>``), the C interface ``c/nnbc_fmi2.c`` with the
FMI 2.0.1 headers (:data:`FMI_HEADERS`, licence in ``c/LICENSE-FMI.txt``) and the
binaries folder (``binaries/linux64``: :func:`platform_folder`).  The variables and
the generated model are :mod:`nnbc.export.fmu.spec`'s; :func:`nnbc.export.fmu.build.build_fmu`
writes the archive.
"""

from __future__ import annotations

import platform
from xml.etree import ElementTree as ET

from nnbc.errors import NnbcError
from nnbc.export.fmu.spec import KINDS, FmuSpec, units_and_experiment

__all__ = ["FMI_HEADERS", "WRAPPER", "model_description", "platform_folder"]

FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
#: The FMI 2.0 functions (generic over the model), in ``c/``.
WRAPPER = "nnbc_fmi2.c"


def platform_folder() -> str:
    """The FMI 2.0 binaries folder of this machine (``linux64``, ``darwin64``, ``win64``)."""
    system = platform.system()
    bits = "64" if platform.architecture()[0] == "64bit" else "32"
    name = {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(system)
    if name is None:
        raise NnbcError(f"export-fmu: no FMI platform name for {system}")
    return name + bits


# --------------------------------------------------------------- modelDescription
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
        causality, _, initial, _ = KINDS[v.kind]
        attrs = {"name": v.name, "valueReference": str(i), "description": v.description,
                 "causality": causality, "variability": v.variability}
        if initial:
            attrs["initial"] = initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        if v.integer:  # an output code: no start (initial="calculated"), no unit
            ET.SubElement(sv, "Integer")
            continue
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
