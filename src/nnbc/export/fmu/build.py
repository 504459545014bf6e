"""The ``.fmu`` archive of an :class:`~nnbc.export.fmu.spec.FmuSpec`, FMI 2.0 or 3.0.

:func:`build_fmu` writes ``modelDescription.xml`` (:mod:`~nnbc.export.fmu.fmi2` or
:mod:`~nnbc.export.fmu.fmi3`), the sources (a source FMU: every file needed to compile
it; ``c/nnbc_fmu_data.h`` is the instance data the two wrappers share), the FMI headers
with their licence, and the shared library for this platform compiled with
``-ffp-contract=off`` and without fast-math (:data:`CFLAGS`), so its double arithmetic
is that of nnbc's kernels.
"""

from __future__ import annotations

import hashlib
import platform
import subprocess
import tempfile
import uuid
import zipfile
from importlib import resources
from pathlib import Path

from nnbc.errors import NnbcError
from nnbc.export._cc import find_cc
from nnbc.export.fmu import fmi2, fmi3
from nnbc.export.fmu.spec import FmuSpec, model_header, model_source

__all__ = ["build_fmu", "CFLAGS", "FMI_VERSIONS"]

#: Compiler flags of the binary: ISO C99, no contraction of a*b+c into a fused
#: multiply-add, no fast-math (IEEE double semantics, as numba's kernels).
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-fno-fast-math",
          "-fvisibility=hidden", "-Wall", "-Wextra")
FMI_VERSIONS = ("2.0", "3.0")
_DATA = "nnbc_fmu_data.h"


def _shared_suffix() -> str:
    return {"Linux": ".so", "Darwin": ".dylib", "Windows": ".dll"}[platform.system()]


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
    from nnbc.fileio import atomic_path

    if fmi_version not in FMI_VERSIONS:
        raise NnbcError(f"--fmi-version: 2.0 or 3.0, got {fmi_version!r}")
    v3 = fmi_version == "3.0"
    pkg = resources.files("nnbc.export.fmu") / "c"
    files = dict(spec.sources)
    files["nnbc_fmu_model.c"] = model_source(spec)
    files[_DATA] = (pkg / _DATA).read_text(encoding="utf-8")  # both wrappers' instance data
    if v3:
        wrapper = (pkg / "nnbc_fmi3.c").read_text(encoding="utf-8")
        files["nnbc_fmi3.c"] = wrapper + fmi3.fmi3_stubs(wrapper)
        headers = fmi3.FMI3_HEADERS
    else:
        files[fmi2.WRAPPER] = (pkg / fmi2.WRAPPER).read_text(encoding="utf-8")
        headers = fmi2.FMI_HEADERS
    for h in headers:
        files[h] = (pkg / h).read_text(encoding="utf-8")
    guid = _guid(spec, files)
    files["nnbc_fmu_model.h"] = model_header(spec, guid)
    c_files = sorted(f for f in files if f.endswith(".c"))
    if v3:
        md = fmi3.model_description3(spec, guid)
        files["buildDescription.xml"] = fmi3.build_description(spec.identifier, c_files)
        folder = fmi3.platform_tuple()
    else:
        md = fmi2.model_description(spec, guid, c_files)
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
            lib_member = f"binaries/{folder or fmi2.platform_folder()}/{lib.name}"
            members[lib_member] = lib.read_bytes()
    path = Path(path)
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w") as zf:
            for name, data in members.items():
                _zip_entry(zf, name, data)
    return {"guid": guid, "files": sorted(members), "binary": lib_member,
            "cflags": " ".join(CFLAGS), "fmi_version": fmi_version}
