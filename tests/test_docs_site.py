"""The documentation site (docs/conf.py): the tour page loses no code, and the whole site
builds with warnings as errors (the README's command)."""

from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _pages():
    spec = importlib.util.spec_from_file_location("nnbc_pages", ROOT / "docs/_ext/nnbc_pages.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_tour_page_has_every_statement_of_the_tour():
    pages = _pages()
    text = (ROOT / "examples/tour.py").read_text(encoding="utf-8")
    page = pages.render(text, "examples/tour.py")
    blocks = page.split("```python\n")[1:]
    code = "\n".join(b.split("\n```", 1)[0] for b in blocks)
    # the code blocks, parsed, are the script (comments and markdown cells aside)
    assert ast.dump(ast.parse(code)) == ast.dump(ast.parse(text))
    # every markdown cell's heading reaches the page as a heading
    heads = [ln[2:] for ln in text.splitlines() if ln.startswith("# #")]
    assert heads and all("\n" + h + "\n" in "\n" + page for h in heads)


def test_api_page_lists_every_public_name():
    import nnbc

    listed = [ln.strip() for ln in _pages().api_page().splitlines() if ln.startswith("   ")
              and not ln.strip().startswith(":")]
    assert sorted(listed) == sorted(nnbc.__all__)


@pytest.mark.slow
def test_site_builds_with_warnings_as_errors(tmp_path):
    for mod in ("sphinx", "myst_parser", "numpydoc"):
        if importlib.util.find_spec(mod) is None:
            pytest.skip(f"{mod} is not installed: pip install '.[docs]'")
    out = tmp_path / "html"
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q",
                           "-b", "html", "-d", str(tmp_path / "doctrees"), str(ROOT / "docs"),
                           str(out)], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    for page in ("index", "readme", "tour", "api", "zone", "_api/nnbc.simulate"):
        assert (out / f"{page}.html").is_file(), page
    html = (out / "_api/nnbc.simulate.html").read_text(encoding="utf-8")
    assert "Parameters" in html and "seed" in html
