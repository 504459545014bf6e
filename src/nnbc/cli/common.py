"""Options and helpers shared by the subcommands (imports nothing heavy: ``nnbc --help``
loads neither numba's kernels, scipy.signal, scipy.optimize nor matplotlib)."""

from __future__ import annotations

import shlex
import sys


def add_run_options(p, workers_help: str = "local processes (default: all cores)",
                    workers: bool = True) -> None:
    """``--quiet``, ``--verbose``, ``--max-memory`` and (optionally) ``--workers``."""
    if workers:
        p.add_argument("--workers", type=int, default=None, help=workers_help)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quiet", action="store_true", help="no progress line")
    g.add_argument("--verbose", action="store_true",
                   help="print the size estimate, each phase and its time")
    add_memory_option(p)


def add_memory_option(p) -> None:
    """``--max-memory`` alone (commands without workers or progress options)."""
    p.add_argument("--max-memory", default=None, metavar="SIZE",
                   help="refuse jobs estimated beyond SIZE (e.g. 2G, 500M; default: half "
                        "of the available memory)")


def add_force_option(p, what: str) -> None:
    """``--force``: replace an existing file nnbc did not write (single-file outputs)."""
    p.add_argument("--force", action="store_true",
                   help=f"replace {what} even if nnbc did not write it")


def apply_run_options(args) -> None:
    """Validate the shared options (one :class:`InputError` naming the flag)."""
    from nnbc.errors import InputError
    from nnbc.scenario import budget

    mm = getattr(args, "max_memory", None)
    budget.set_limit(None if mm is None else budget.parse_size(mm))
    w = getattr(args, "workers", None)
    if w is not None and w < 1:
        raise InputError(f"must be at least 1, got {w}", source="--workers")


def workers(args) -> int:
    """The number of worker processes: ``--workers`` or the machine's default."""
    from nnbc.parallel import default_workers

    w = getattr(args, "workers", None)
    return default_workers() if w is None else w


def command_line() -> str:
    """The command as typed (for manifests and reports)."""
    return "nnbc " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def say(args, text: str) -> None:
    """A phase line on stderr with ``--verbose``."""
    if getattr(args, "verbose", False):
        print(f"  {text}", file=sys.stderr, flush=True)


def warn(args, scn) -> None:
    """The scenario's warnings (:attr:`nnbc.scenario.spec.Scenario.warnings`: what runs
    but probably not as meant), one line each on stderr."""
    for w in scn.warnings:
        print(f"nnbc {args.command}: warning: {w}", file=sys.stderr, flush=True)
