"""``nnbc explore``: an interactive tuning page (Bokeh server) on the public API.

:mod:`nnbc.explore.session` holds the computation (no web code: settings -> scenario
document -> runs, metrics, exported TOML); :mod:`nnbc.explore.app` the Bokeh page and
server (optional extra ``pip install '.[explore]'``).  See docs/explore.md.
"""
