"""Compiled == plain Python (``NUMBA_DISABLE_JIT=1``), bit for bit, for everything the
kernels do: one subprocess runs tests/kernels/_uncompiled_run.py uncompiled, this process runs it
compiled, and every logged sample, metric and final state must agree."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
import _uncompiled_run  # noqa: E402


def test_compiled_equals_uncompiled_bit_for_bit(tmp_path):
    out = tmp_path / "nojit.npz"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1",
               PYTHONPATH=str(HERE.parents[1] / "src") + os.pathsep + os.environ.get("PYTHONPATH",
                                                                                 ""))
    subprocess.run([sys.executable, str(HERE / "_uncompiled_run.py"), str(out)], env=env,
                   check=True, timeout=900)
    assert _uncompiled_run.compiled()  # this process really runs the compiled kernels
    want = _uncompiled_run.runs()
    with np.load(out) as got:
        assert not bool(got["jit"])  # and the subprocess really did not
        assert set(got.files) - {"jit"} == set(want)
        for key, val in want.items():
            assert np.array_equal(got[key], val, equal_nan=val.dtype.kind == "f"), key
