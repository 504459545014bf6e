"""Command line: one parser, one error boundary; one module per command in ``nnbc.cli``
(``reproduce``/``run``, ``design-lead``, ``identify``, ``sweep``, ``robustness``,
``heldout``, ``export-c``/``verify-c``, ``export-fmu``), each
with ``add_parser(subparsers)`` and its ``cmd_*``.

Errors in the input (scenario files, data, options) print one line on stderr naming the
file and key and exit with status 2; nothing is written before the inputs are validated,
and a command's output folder is swapped in whole at the end (docs/outputs.md).  Ctrl-C,
SIGTERM and SIGHUP print one line and exit with status 128 + the signal number (130, 143,
129; :mod:`nnbc.cli.interrupt`).  Building the parser imports no numerical
library (``nnbc --help`` loads neither numba's kernels, scipy nor matplotlib).
"""

from __future__ import annotations

import argparse
import os
import sys

from nnbc import __version__

#: The modules of the subcommands, in help order.
COMMANDS = ("run", "design_lead", "identify", "sweep", "robustness", "heldout", "export", "fmu",
            "explore")


def build_parser() -> argparse.ArgumentParser:
    """The ``nnbc`` argument parser with every sub-command."""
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


def main(argv=None, *, _final: bool = False) -> int:
    """Run the command line ``argv``; returns the exit status (2 for bad input, 128+n on a
    signal).  ``_final`` (:func:`entry`): the process ends after it, so the handled
    signals are left ignored instead of restored (see :func:`entry`)."""
    from nnbc.cli import interrupt

    old_handlers = interrupt.install()  # SIGTERM and SIGHUP as SIGINT, from here on
    command = "?"
    try:
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            command = args.command or "?"
            if not getattr(args, "func", None):
                parser.print_help()
                return 2
            return _run(args)
        finally:
            from nnbc import fileio

            fileio.release_locks()  # the --out locks this command holds
            budget = sys.modules.get("nnbc.scenario.budget")
            if budget is not None:
                budget.set_limit(None)  # --max-memory is this command's
    except KeyboardInterrupt as exc:
        # an interrupt before the command started or while its error was reported
        code = interrupt.status(exc)
        interrupt.calm()
        _interrupted(command, code)
        return code
    finally:
        if _final:
            interrupt.ignore()
        else:
            interrupt.restore(old_handlers)


def entry() -> None:
    """The ``nnbc`` program (console script, ``python -m nnbc``): :func:`main`, then exit
    with its status.  A finished command's result is final (its folder swapped in, its
    status chosen): a signal that arrives while the interpreter shuts down (not short:
    most of it the teardown of compiled code, no Python frame) is ignored, where the
    default action of a restored handler would end the finished command with -SIGINT or
    -SIGTERM.

    A command that failed or was interrupted ends with ``os._exit`` once its output is
    settled (folder restored, locks released, message written): the interpreter's own
    shutdown would join the process pool's manager thread, which can wait forever for
    workers that were just terminated (seen in ``test_signal_to_the_main_process_only``
    with two workers)."""
    code = main(_final=True)
    if code:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # the terminal is gone (SIGHUP)
                pass
        os._exit(code)
    sys.exit(code)


def _interrupted(command: str, code: int) -> None:
    from nnbc.cli import interrupt

    how = "" if code == 130 else f" by {interrupt.name(code - 128)}"
    try:
        print(f"nnbc {command}: interrupted{how} (the output folder is unchanged)",
              file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr gone with the terminal (SIGHUP)
        pass


#: Options naming a file or folder to write: an empty value is an error, not the default.
PATH_OPTIONS = ("out", "report")


def _check_paths(args) -> None:
    from nnbc.errors import InputError

    for name in PATH_OPTIONS:
        if getattr(args, name, None) == "":
            raise InputError("empty path (leave the option out for the default)",
                             source=f"--{name}")


def _run(args) -> int:
    """The command with its error boundary: one line per error, no traceback."""
    from concurrent.futures import BrokenExecutor

    from nnbc.cli import interrupt

    try:
        try:
            _check_paths(args)
            return int(args.func(args) or 0)
        except BrokenExecutor:
            # a worker killed by the same signal as this process (a process group's
            # SIGTERM) can be noticed before the signal's handler runs here
            import time

            time.sleep(0.2)
            raise
    except KeyboardInterrupt as exc:
        code = interrupt.status(exc)
        interrupt.calm()
        _interrupted(args.command, code)
        return code
    except BrokenExecutor as exc:
        interrupt.calm()
        print(f"nnbc {args.command}: error: a worker process ended unexpectedly "
              f"({_one_line(exc)}); the output folder is unchanged", file=sys.stderr)
        return 1
    except MemoryError:
        print(f"nnbc {args.command}: error: out of memory (use --max-memory, fewer seeds, "
              "shorter experiments or simulation.decimate)", file=sys.stderr)
        return 2
    except OSError as exc:
        if getattr(args, "verbose", False):
            import traceback

            traceback.print_exc()
        if exc.filename is not None and exc.strerror:  # the file, without [Errno N]
            print(f"nnbc {args.command}: error: cannot write {exc.filename} ({exc.strerror})"
                  if exc.errno in (28, 122, 27) else
                  f"nnbc {args.command}: error: {exc.filename}: {exc.strerror}",
                  file=sys.stderr)
        else:
            print(f"nnbc {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except ValueError as exc:
        if getattr(args, "verbose", False):
            import traceback

            traceback.print_exc()
        print(f"nnbc {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2

if __name__ == "__main__":  # pragma: no cover
    entry()
