"""Command line: one parser, one error boundary; one module per command in ``nnbc.cli``
(``reproduce``/``run``, ``design-lead``, ``identify``, ``sweep``, ``robustness``,
``heldout``, ``export-c``/``verify-c``, ``export-fmu``), each
with ``add_parser(subparsers)`` and its ``cmd_*``.

Errors in the input (scenario files, data, options) print one line on stderr naming the
file and key and exit with status 2; nothing is written before the inputs are validated,
and a command's output folder is swapped in whole at the end (docs/outputs.md).  Ctrl-C
prints one line and exits with status 130.  Building the parser imports no numerical
library (``nnbc --help`` loads neither numba's kernels, scipy nor matplotlib).
"""

from __future__ import annotations

import argparse
import sys

from nnbc import __version__

#: The modules of the subcommands, in help order.
COMMANDS = ("run", "design_lead", "identify", "sweep", "robustness", "heldout", "export", "fmu",
            "explore")


def build_parser() -> argparse.ArgumentParser:
    import importlib

    p = argparse.ArgumentParser(
        prog="nnbc",
        description="Neural-network null-bias compensation for electro-hydraulic "
                    "flight-control actuators (Bodur, Hancioglu, Efe).")
    p.add_argument("--version", action="version", version=f"nnbc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"nnbc.cli.{name}").add_parser(sub)
    return p


def _one_line(exc: BaseException) -> str:
    msg = " ".join(str(exc).split())
    return msg or type(exc).__name__


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"nnbc {args.command}: interrupted (the output folder is unchanged)",
              file=sys.stderr)
        return 130
    except MemoryError:
        print(f"nnbc {args.command}: error: out of memory (use --max-memory, fewer seeds, "
              "shorter experiments or simulation.decimate)", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        if getattr(args, "verbose", False):
            import traceback

            traceback.print_exc()
        print(f"nnbc {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
