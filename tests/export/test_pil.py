"""Processor in the loop (:mod:`nnbc.export.pil`): the C built for a Cortex-M and run
under QEMU equals the host build.  Needs ``apt-get install gcc-arm-none-eabi
libnewlib-arm-none-eabi qemu-system-arm`` (the test says so when it skips)."""

from __future__ import annotations

import json
import sys

import pytest
from export_helpers import (
    ROOT,
)

from nnbc.export import c as cexp
from nnbc.export import pil


# ------------------------------------------------------------------ Cortex-M
@pytest.mark.skipif(bool(pil.missing_tools()),
                    reason=f"needs {', '.join(pil.missing_tools())}: {pil.INSTALL}")
def test_cortex_m_qemu_equals_host(scn, tmp_path):
    """M7 (double) and M4F (float) under QEMU reproduce the host build bit for bit on a
    recorded closed-loop sequence; the M7 run equals the Python kernel; NN step under
    20 kB of code and 2 kB of stack (nn-tracking-sigma and nn-zone)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import embedded
    finally:
        sys.path.pop(0)
    # nn-zone over 5000 samples: its chatter law (Z5b) moves both edges in the sequence
    for name, n in (("nn-tracking-sigma", 600), ("nn-zone", 5000)):
        for target in ("cortex-m7", "cortex-m4f"):
            r = embedded.run_one(scn, name, target, n, tmp_path)
            assert r["qemu_status"] == "done" and r["qemu_lines"] == n + 1
            assert r["qemu_equals_host"] and r["host_equals_sil"], r
            assert r["code_bytes"] + r["rodata_bytes"] < 20_000
            assert r["stack_bound_bytes"] < 2048
            assert r["stack_kinds"] == ["static"]
            assert r["data_bytes"] == r["bss_bytes"] == 0  # no mutable global
            if target == "cortex-m7":
                assert r["qemu_equals_python_kernel"]
            info = json.loads(cexp.generate(scn, name, r["real"])["nnbc_export.json"])
            assert r["state_bytes"] == info["state_bytes"]
