"""The package's layers import in one direction only (docs/architecture.md), and every
compiled function lives in nnbc.kernels."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "src" / "nnbc"

#: sub-package -> rank; a module may import only its own or lower ranks.  The top-level
#: utility modules (errors, io, parallel, _jitcache) are rank 0.5: below everything but
#: the kernels, importing no sub-package.
RANK = {"kernels": 0, "model": 1, "compensators": 2, "scenario": 2.5, "sim": 3,
        "studies": 4, "identify": 4,
        "export": 4, "report": 5, "explore": 6, "cli": 7}
UTIL = 0.5


def _rank(mod: str) -> float | None:
    parts = mod.split(".")
    if parts[0] != "nnbc":
        return None
    if len(parts) == 1:
        return 8  # the package itself (its lazy API): only for the command line's top
    if parts[1] in RANK:
        return RANK[parts[1]]
    if parts[1] == "__main__":
        return 8
    return UTIL


def _imports(path: Path):
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                raise AssertionError(f"{path}:{node.lineno}: relative import (use nnbc.X)")
            if node.module == "nnbc":  # from nnbc import X: a module, the version or the API
                for a in node.names:
                    if (PKG / a.name).is_dir() or (PKG / f"{a.name}.py").is_file():
                        yield node.lineno, f"nnbc.{a.name}"
                    elif a.name != "__version__":
                        yield node.lineno, "nnbc"
            elif node.module:
                yield node.lineno, node.module


def _module(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    return ".".join(rel.parts).removesuffix(".__init__")


def test_imports_go_down_the_layers():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        mod = _module(path)
        own = _rank(mod)
        for line, target in _imports(path):
            r = _rank(target)
            if r is None or mod in ("nnbc", "nnbc.__main__"):
                continue
            if target == "nnbc" and not mod.startswith("nnbc.cli"):
                bad.append(f"{mod}:{line} imports the package API 'nnbc' (import the module)")
            elif own == UTIL and r > UTIL and r != 8:
                bad.append(f"{mod}:{line} (utility) imports {target}")
            elif own == 0 and r != 0:
                bad.append(f"{mod}:{line} (kernels) imports {target}")
            elif r > own and r != 8:
                bad.append(f"{mod}:{line} imports the higher layer {target}")
    assert not bad, "\n".join(bad)


def test_every_njit_is_in_kernels():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        if path.parent.name == "kernels":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.Name, ast.Attribute)):
                name = getattr(node, "id", getattr(node, "attr", None))
                if name in ("njit", "jit", "vectorize", "guvectorize", "cfunc"):
                    bad.append(f"{_module(path)}:{node.lineno}: {name}")
    assert not bad, "numba outside nnbc.kernels:\n" + "\n".join(bad)


def test_kernels_hold_only_compiled_code_and_records():
    """Every function defined in nnbc.kernels is compiled, but for the documented
    helpers that describe the kernels' memory (layout, nn_settings)."""
    allowed = {"layout", "nn_settings"}
    bad = []
    for path in sorted((PKG / "kernels").glob("*.py")):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.FunctionDef) and node.name not in allowed:
                decos = [ast.unparse(d) for d in node.decorator_list]
                if not any(d.startswith("njit") for d in decos):
                    bad.append(f"{path.name}: {node.name}")
    assert not bad, bad
