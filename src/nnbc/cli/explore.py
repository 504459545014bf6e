"""``nnbc explore [SCENARIO] [--port N] [--no-browser]``: the interactive tuning page."""

from __future__ import annotations

from pathlib import Path


def add_parser(sub) -> None:
    r = sub.add_parser(
        "explore", help="interactive tuning page in the browser (Bokeh server, 127.0.0.1)",
        description="Serve a local page (http://127.0.0.1:PORT/) with the reference, the "
                    "conditions, the lead design and the compensators as controls, the "
                    "responses, the Bode plot and the metrics redrawn as a control moves, "
                    "and an export of the settings as a scenario TOML for `nnbc run`. "
                    "Needs the optional extra: pip install 'nnbc[explore]'.")
    r.add_argument("scenario", nargs="?", default=None,
                   help="start from this scenario file (its first condition, experiment, "
                        "and its compensators); default: the paper's pulse experiment")
    r.add_argument("--port", type=int, default=5006, help="port (default %(default)s)")
    r.add_argument("--no-browser", action="store_true", help="do not open a browser")
    r.add_argument("--out", default="nnbc-explore",
                   help="folder the export button writes to (default: %(default)s)")
    r.set_defaults(func=cmd_explore)


def cmd_explore(args) -> int:
    from nnbc.explore.session import settings_from_scenario

    if not 0 < args.port < 65536:
        raise ValueError(f"--port: must be in 1..65535, got {args.port}")
    settings = settings_from_scenario(args.scenario) if args.scenario else None
    try:
        from nnbc.explore.app import serve
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split(".")[0] in ("bokeh", "tomli_w"):
            raise ValueError(f"explore: needs the package {exc.name.split('.')[0]!r}: "
                             "pip install 'nnbc[explore]' (bokeh, tomli-w)") from None
        raise
    serve(settings, port=args.port, open_browser=not args.no_browser, out_dir=Path(args.out))
    return 0
