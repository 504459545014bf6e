"""The public API (``nnbc/__init__.py``): every name resolves, carries a numpydoc docstring
that documents each of its parameters (in the spirit of python-control's
docstrings_test), the README's Python example runs, ``python -m nnbc`` works and the
command line's start-up imports no heavy library."""

import enum
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc

import nnbc

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT / "src"))


def test_all_names_resolve():
    assert sorted(nnbc.__all__) == nnbc.__all__ and len(set(nnbc.__all__)) == len(nnbc.__all__)
    for name in nnbc.__all__:
        assert getattr(nnbc, name) is not None, name
        assert name in dir(nnbc)
    with pytest.raises(AttributeError):
        nnbc.no_such_name  # noqa: B018


def _documented(doc) -> set:
    names = set()
    for section in ("Parameters", "Other Parameters", "Attributes"):
        for p in doc[section]:
            names.update(n.strip().lstrip("*") for n in p.name.split(","))
    return names


@pytest.mark.parametrize("name", [n for n in nnbc.__all__
                                  if callable(getattr(nnbc, n))
                                  and not isinstance(getattr(nnbc, n), dict)])
def test_numpydoc_documents_every_parameter(name):
    obj = getattr(nnbc, name)
    if inspect.ismodule(obj):  # a callable package (nnbc.identify): its function
        obj = obj.__wrapped__
    assert inspect.getdoc(obj), f"{name}: no docstring"
    if inspect.isclass(obj) and issubclass(obj, (BaseException, enum.Enum)):
        return  # exceptions and enums: a docstring is enough
    if inspect.isclass(obj):
        doc = ClassDoc(obj, config={"show_class_members": False})
        sig = inspect.signature(obj)
    else:
        doc = FunctionDoc(obj)
        sig = inspect.signature(obj)
    params = [p for p in sig.parameters.values()
              if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL,)]
    missing = [p.name for p in params
               if (p.name if p.kind != p.VAR_KEYWORD else p.name) not in _documented(doc)]
    assert not missing, f"{name}: parameters not in its docstring: {missing}"


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    part = text.split("## Python API", 1)[1]
    m = re.search(r"```python\n(.*?)```", part, re.S)
    assert m, "README: no python block under '## Python API'"
    return m.group(1)


def test_readme_python_example_runs(tmp_path):
    code = _readme_example()
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=ENV,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.strip(), "the example prints its result"


def test_python_dash_m_nnbc_is_the_command_line():
    p = subprocess.run([sys.executable, "-m", "nnbc", "--help"], env=ENV, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0 and "reproduce" in p.stdout


def test_help_imports_no_heavy_library():
    """``nnbc --help`` builds the whole parser without scipy.signal, scipy.optimize,
    matplotlib or numba's compiled kernels (each command imports its study when it runs)."""
    p = subprocess.run([sys.executable, "-X", "importtime", "-m", "nnbc", "--help"], env=ENV,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0
    mods = {line.split("|")[-1].strip() for line in p.stderr.splitlines() if "|" in line}
    heavy = sorted(m for m in mods if m.split(".")[0] == "matplotlib"
                   or m.startswith(("scipy.signal", "scipy.optimize", "nnbc.kernels")))
    assert not heavy, heavy
