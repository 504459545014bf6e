"""Documentation in the code (issue #20 item 8): at least 95 % of the public functions
and classes of nnbc carry a docstring (a method that overrides a documented method of
its base class inherits that one, as ``inspect.getdoc`` does); every compiled stage
(``inline="always"``) has one naming its equation or role; every code enum member is
described where it is defined."""

import ast
from pathlib import Path

import nnbc

PKG = Path(nnbc.__file__).resolve().parent
MIN_SHARE = 0.95


def _trees():
    return {p: ast.parse(p.read_text(), str(p)) for p in sorted(PKG.rglob("*.py"))}


def _classes(trees) -> dict:
    """Class name -> ClassDef over the package (names are unique enough for bases)."""
    out = {}
    for tree in trees.values():
        for n in ast.walk(tree):
            if isinstance(n, ast.ClassDef):
                out.setdefault(n.name, n)
    return out


def _inherited_doc(cls: ast.ClassDef, name: str, classes: dict, seen=()) -> bool:
    for b in cls.bases:
        base = classes.get(b.id if isinstance(b, ast.Name) else getattr(b, "attr", ""))
        if base is None or base.name in seen:
            continue
        for n in base.body:
            if isinstance(n, ast.FunctionDef) and n.name == name and ast.get_docstring(n):
                return True
        if _inherited_doc(base, name, classes, seen + (base.name,)):
            return True
    return False


def public_definitions():
    """``(where, documented)`` of every public function, class and method of nnbc."""
    trees = _trees()
    classes = _classes(trees)
    out = []

    def visit(path, body, cls):
        for n in body:
            if not isinstance(n, (ast.FunctionDef, ast.ClassDef)) or n.name.startswith("_"):
                continue
            doc = bool(ast.get_docstring(n)) or (
                cls is not None and isinstance(n, ast.FunctionDef)
                and _inherited_doc(cls, n.name, classes))
            out.append((f"{path.relative_to(PKG.parent)}:{n.lineno} {n.name}", doc))
            if isinstance(n, ast.ClassDef):
                visit(path, n.body, n)

    for path, tree in trees.items():
        visit(path, tree.body, None)
    return out


def test_public_definitions_are_documented():
    defs = public_definitions()
    missing = [w for w, d in defs if not d]
    share = 1 - len(missing) / len(defs)
    assert len(defs) > 300  # the walk sees the package
    assert share >= MIN_SHARE, (f"{share:.1%} documented (< {MIN_SHARE:.0%}); missing:\n"
                                + "\n".join(missing))


def test_every_compiled_stage_has_a_docstring():
    bad = []
    for path in sorted((PKG / "kernels").glob("*.py")):
        for n in ast.parse(path.read_text()).body:
            if isinstance(n, ast.FunctionDef) and any(
                    "inline" in ast.unparse(d) for d in n.decorator_list) \
                    and not ast.get_docstring(n):
                bad.append(f"{path.name}:{n.lineno} {n.name}")
    assert not bad, "stages without a docstring:\n" + "\n".join(bad)


def test_code_enums_describe_every_member():
    """Each member of the code enums is documented where it is defined (a ``#:`` comment
    or a docstring-like string after it), so the codes are read in one place."""
    path = PKG / "kernels" / "codes.py"
    lines = path.read_text().splitlines()
    tree = ast.parse("\n".join(lines))
    bad = []
    for cls in (n for n in tree.body if isinstance(n, ast.ClassDef)):
        if not any(isinstance(b, ast.Name) and b.id.endswith("Enum") for b in cls.bases) \
                and not any("Enum" in ast.unparse(b) for b in cls.bases):
            continue
        assert ast.get_docstring(cls), cls.name
        body = cls.body
        for i, n in enumerate(body):
            if not (isinstance(n, ast.Assign) and isinstance(n.targets[0], ast.Name)):
                continue
            before = lines[n.lineno - 2].strip() if n.lineno >= 2 else ""
            same = lines[n.lineno - 1]
            after = body[i + 1] if i + 1 < len(body) else None
            documented = (before.startswith("#:") or "#" in same.split("=", 1)[1]
                          or (isinstance(after, ast.Expr)
                              and isinstance(getattr(after, "value", None), ast.Constant)))
            if not documented:
                bad.append(f"{cls.name}.{n.targets[0].id}")
    assert not bad, "code members without a description:\n" + "\n".join(bad)
