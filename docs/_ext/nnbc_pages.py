"""Sphinx extension: the two generated pages, the tour and the API reference's index.

``tour.md``: examples/tour.py rendered as a page, from its ``# %%`` cells.

jupytext's "percent" format: ``# %% [markdown]`` cells are markdown with the leading
``# `` removed; ``# %%`` cells are Python, shown as code blocks.  The tour is not run at
build time (it compiles kernels and identifies a model: ~20 s); the page says how to run
it.

``api.rst``: one autosummary entry per name of ``nnbc.__all__``, in the order of
``nnbc._API`` (grouped by layer), so the reference cannot miss a public name.

Both are written next to conf.py before Sphinx reads the sources and are not committed
(docs/.gitignore).
"""

from __future__ import annotations

from pathlib import Path


def cells(text: str) -> list[tuple[str, str]]:
    """The ``(kind, source)`` cells of a percent-format script (kind: markdown or code)."""
    out: list[tuple[str, list[str]]] = []
    for line in text.splitlines():
        if line.startswith("# %%"):
            out.append(("markdown" if "[markdown]" in line else "code", []))
        elif out:
            out[-1][1].append(line)
        elif line.strip():
            out.append(("code", [line]))
    return [(kind, "\n".join(body).strip("\n")) for kind, body in out if "".join(body).strip()]


def render(text: str, source: str) -> str:
    """Markdown (MyST) of a percent-format script."""
    parts = []
    for kind, body in cells(text):
        if kind == "markdown":
            parts.append("\n".join(ln[2:] if ln.startswith("# ") else ln.lstrip("#")
                                   for ln in body.splitlines()))
        else:
            parts.append(f"```python\n{body}\n```")
    parts.append(f"*This page is rendered from `{source}` (not executed while the site is "
                 f"built): run it with `python {source}` or open it as a notebook.*")
    return "\n\n".join(parts) + "\n"


def api_page() -> str:
    """reStructuredText of the API reference's index: every name of ``nnbc.__all__``."""
    import nnbc

    names = [n for n in nnbc._API if n in nnbc.__all__]
    assert sorted(names) == sorted(nnbc.__all__), "nnbc._API and nnbc.__all__ differ"
    head = ["API reference", "=============", "",
            "Everything the commands do is a function of ``nnbc``; these are the names of",
            "``nnbc.__all__`` (the public API), generated from their numpydoc docstrings.",
            "", ".. currentmodule:: nnbc", "", ".. autosummary::", "   :toctree: _api",
            "   :nosignatures:", ""]
    return "\n".join(head + [f"   {n}" for n in names]) + "\n"


def _put(path: Path, text: str) -> None:
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def _write(app, config=None) -> None:
    here = Path(app.confdir)
    src = here.parent / "examples" / "tour.py"
    _put(here / "tour.md", render(src.read_text(encoding="utf-8"), "examples/tour.py"))
    _put(here / "api.rst", api_page())


def setup(app):
    # before autosummary scans the sources for its stubs (builder-inited)
    app.connect("config-inited", _write)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
