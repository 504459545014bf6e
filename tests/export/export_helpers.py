"""Shared pieces of the C export tests: the exportable compensators, an export into a
folder, readers of the generated constants and tables, the host compile."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from nnbc.export import c as cexp
from nnbc.export import sil

ROOT = Path(__file__).resolve().parents[2]
EXPORTABLE = ("constant-bias", "lead-integral", "lead-integral-gated", "adaptive-inverse",
              "nn-paper", "nn-sat", "nn-selmic-lewis", "nn-tracking", "nn-tracking-sigma",
              "nn-zone", "nn-null")
#: the compensators the issue requires bit-identical in double
REQUIRED = ("constant-bias", "lead-integral", "lead-integral-gated", "adaptive-inverse",
            "nn-tracking-sigma", "nn-zone", "nn-null")

needs_cc = pytest.mark.skipif(shutil.which("gcc") is None,
                              reason="needs gcc: apt-get install gcc")


def _export(scn, tmp_path, name, real="double", seed=0):
    d = tmp_path / f"{name}-{real}-{seed}"
    cexp.write_export(cexp.generate(scn, name, real, seed), d)
    return d


# ------------------------------------------------------------------ generation
_HEX = re.compile(r"\(?(-?0x[0-9a-f]+(?:\.[0-9a-f]*)?p[+-]\d+)f?\)?")


def _array(src: str, name: str) -> np.ndarray:
    m = re.search(rf"static const nnbc_real {name}\[(\d+)\] = \{{(.*?)\}};", src, re.S)
    assert m, name
    vals = [float.fromhex(x) for x in _HEX.findall(m.group(2))]
    assert len(vals) == int(m.group(1))
    return np.array(vals)


def _define(src: str, name: str) -> float:
    m = re.search(rf"#define {name} \(?(-?0x[0-9a-fp.+-]+?)f?\)? /\*", src)
    assert m, name
    return float.fromhex(m.group(1))


# ------------------------------------------------------------------ compilers
def _compile(cc, d, extra=()):
    return subprocess.run([cc, *sil.HOST_FLAGS, *extra, "-c", str(d / "nnbc_ctrl.c"), "-o",
                           str(d / f"x-{Path(cc).name}.o")], capture_output=True, text=True)

