"""``nnbc explore [SCENARIO] [--port N] [--no-browser]``: the interactive tuning page."""

from __future__ import annotations

from pathlib import Path

from nnbc.errors import InputError, NnbcError


def add_parser(sub) -> None:
    """Register ``nnbc explore`` and its options."""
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
    """``nnbc explore``: serve the tuning page on 127.0.0.1 until interrupted."""
    from nnbc.explore.session import settings_from_scenario

    if not 0 < args.port < 65536:
        raise InputError(f"must be in 1..65535, got {args.port}", source="--port")
    settings = settings_from_scenario(args.scenario) if args.scenario else None
    try:
        from nnbc.explore.app import serve
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split(".")[0] in ("bokeh", "tomli_w"):
            raise NnbcError(f"explore: needs the package {exc.name.split('.')[0]!r}: "
                            "pip install 'nnbc[explore]' (bokeh, tomli-w)") from None
        raise
    _check_port(args.port)
    try:
        serve(settings, port=args.port, open_browser=not args.no_browser,
              out_dir=Path(args.out))
    except OSError as exc:
        if exc.errno in _IN_USE:
            raise _port_in_use(args.port) from None
        raise
    return 0


def _port_in_use(port: int):
    from nnbc.errors import InputError

    return InputError(f"port {port} on 127.0.0.1 is in use (another nnbc explore, or another "
                      "server); choose another --port", source="--port")


def _check_port(port: int) -> None:
    """Refuse a port another server listens on, before the page is built (one line
    naming ``--port``, not the server's ``[Errno 98] Address already in use``)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the Bokeh server does
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            if exc.errno in _IN_USE:
                raise _port_in_use(port) from None
            raise


_IN_USE = {98, 48, 10048}  # EADDRINUSE on Linux, macOS, Windows
