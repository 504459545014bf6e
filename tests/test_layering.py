"""The package's layers import in one direction only (docs/architecture.md), and every
compiled function lives in nnbc.kernels."""

import ast
from pathlib import Path

import pytest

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
    helpers that describe the kernels' memory (layout, nn_settings, slots)."""
    allowed = {"layout", "nn_settings", "slots"}
    bad = []
    for path in sorted((PKG / "kernels").glob("*.py")):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.FunctionDef) and node.name not in allowed:
                decos = [ast.unparse(d) for d in node.decorator_list]
                if not any(d.startswith("njit") for d in decos):
                    bad.append(f"{path.name}: {node.name}")
    assert not bad, bad


#: Sub-packages of one rank that may import each other: none (studies, identify and export
#: are independent rooms; what two of them share lives in a lower layer).  An edge here
#: would be ``("studies", "export")``: studies may import export.
ALLOWED_PEER_EDGES: set = set()


def _module_targets(path: Path):
    """``(line, module)`` for every nnbc module ``path`` imports: ``from a.b import c``
    names ``a.b.c`` where that is a module (a submodule imported through its package),
    else ``a.b``."""
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("nnbc"):
            for a in node.names:
                cand = f"{node.module}.{a.name}"
                rel = Path(*cand.split(".")[1:])
                if (PKG / f"{rel}.py").is_file() or (PKG / rel / "__init__.py").is_file():
                    yield node.lineno, cand
                else:
                    yield node.lineno, node.module


def test_peer_layers_do_not_import_each_other():
    """studies, identify and export share a rank; none imports another (an export that
    needs a study's result takes it as an argument)."""
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        mod = _module(path).split(".")
        for line, target in _imports(path):
            tgt = target.split(".")
            if (len(mod) > 1 and len(tgt) > 1 and mod[1] != tgt[1]
                    and mod[1] in RANK and tgt[1] in RANK
                    and RANK[mod[1]] == RANK[tgt[1]]
                    and (mod[1], tgt[1]) not in ALLOWED_PEER_EDGES):
                bad.append(f"{'.'.join(mod)}:{line} imports its peer {target}")
    assert not bad, "\n".join(bad)


def test_no_import_cycles_inside_a_package():
    """The modules of each sub-package import each other without a cycle (function-level
    imports included: a cycle deferred into a function is still a cycle of the design)."""
    graph: dict[str, set] = {}
    for path in sorted(PKG.rglob("*.py")):
        mod = _module(path)
        graph.setdefault(mod, set())
        for _, target in _module_targets(path):
            same = target.split(".")[:2] == mod.split(".")[:2]
            pkg_init = target == ".".join(mod.split(".")[:2])  # the package's own __init__
            if same and target != mod and not pkg_init:
                graph[mod].add(target)
    cycles = []
    state: dict[str, int] = {}

    def visit(u, stack):
        state[u] = 1
        stack.append(u)
        for v in sorted(graph.get(u, ())):
            if state.get(v) == 1:
                cycles.append(" -> ".join(stack[stack.index(v):] + [v]))
            elif v in graph and state.get(v) is None:
                visit(v, stack)
        stack.pop()
        state[u] = 2

    for m in sorted(graph):
        if state.get(m) is None:
            visit(m, [])
    assert not cycles, "\n".join(cycles)


#: What a renderer may not import: the driver, the loop, the kernels (their codes and
#: records describe results and may be read).
RENDER_FORBIDDEN = ("nnbc.sim.driver", "nnbc.sim.loop", "nnbc.sim.lanes", "nnbc.sim.simulate",
                    "nnbc.sim.inputs", "nnbc.kernels")
RENDER_ALLOWED = ("nnbc.kernels.codes", "nnbc.kernels.records")


def test_report_renders_only():
    bad = []
    for path in sorted((PKG / "report").rglob("*.py")):
        for line, target in _module_targets(path):
            if (target.startswith(RENDER_FORBIDDEN)
                    and not target.startswith(RENDER_ALLOWED)):
                bad.append(f"{_module(path)}:{line} imports {target}")
    assert not bad, "report/ renders results; it runs nothing:\n" + "\n".join(bad)


def _stage_calls(func: ast.FunctionDef, stages: set, skip_general: bool) -> list[str]:
    """The stage calls of the sample loop ``for k in range(n)`` of ``func``, in source
    order; with ``skip_general`` the ``else`` branches of ``if fast:`` (the general plant
    structure, which the lanes loop does not run) are left out; an ``if``/``else`` whose
    branches call the same stages (two variants of one call) counts once."""
    loop = next(n for n in ast.walk(func) if isinstance(n, ast.For)
                and isinstance(n.target, ast.Name) and n.target.id == "k")
    out = []

    def walk(node):
        if (skip_general and isinstance(node, ast.If) and isinstance(node.test, ast.Name)
                and node.test.id == "fast"):
            for child in node.body:
                walk(child)
            return
        if isinstance(node, ast.If) and node.orelse:  # two variants of one stage call
            body, orelse = _calls_of(node.body), _calls_of(node.orelse)
            if body == orelse:
                walk(node.test)
                out.extend(body)
                return
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in stages:
            out.append(node.func.id)
        for child in ast.iter_child_nodes(node):
            walk(child)

    def _calls_of(stmts):
        saved = out[:]
        del out[:]
        for st in stmts:
            walk(st)
        got = out[:]
        out[:] = saved
        return got

    for stmt in loop.body:
        walk(stmt)
    return out


def test_single_run_and_lanes_loops_call_the_same_stages_in_order():
    """The two loops are compositions of the same stages (plant, sensor, lead): the same
    calls in the same order (a stage restated in one loop would be missing here)."""
    stages = set()
    for name in ("plant", "sensor", "lead"):
        for node in ast.parse((PKG / "kernels" / f"{name}.py").read_text()).body:
            if isinstance(node, ast.FunctionDef) and any(
                    "inline" in ast.unparse(d) for d in node.decorator_list):
                stages.add(node.name)

    def func(mod, name):
        tree = ast.parse((PKG / "kernels" / f"{mod}.py").read_text())
        return next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == name)

    single = _stage_calls(func("loop", "closed_loop"), stages, skip_general=True)
    lanes = _stage_calls(func("lanes", "closed_loop_lanes"), stages, skip_general=False)
    assert len(single) >= 10, single  # the test sees the loop
    assert single == lanes


#: Packages whose tests mirror their modules: tests/<pkg>/test_<module>.py per module
#: (a private module ``_x`` is tested through its users).
MIRRORED = ("sim",)


@pytest.mark.parametrize("pkg", MIRRORED)
def test_tests_mirror_the_modules(pkg):
    tests = Path(__file__).parent / pkg
    missing = [m.name for m in sorted((PKG / pkg).glob("*.py"))
               if not m.name.startswith("_")
               and not (tests / f"test_{m.name}").is_file()]
    assert not missing, f"modules of nnbc/{pkg} without tests/{pkg}/test_<module>.py: {missing}"
