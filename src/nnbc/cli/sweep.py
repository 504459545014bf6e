"""``nnbc sweep SWEEP.toml``: parameter sweeps (see :mod:`nnbc.studies.sweep`)."""

from __future__ import annotations

import sys
from pathlib import Path

from nnbc.cli.common import add_run_options, apply_run_options, command_line

EXTRA = "pip install 'nnbc[sweep]'"


def check_extras(args) -> None:
    """``--scheduler`` needs Dask distributed: say what to install (one line)."""
    import importlib.util

    from nnbc.errors import InputError

    if args.scheduler is not None and importlib.util.find_spec("distributed") is None:
        raise InputError(f"needs the Dask 'distributed' package: {EXTRA} (or pip install "
                         "'dask[distributed]')", source="--scheduler")


def cmd_sweep(args) -> int:
    """``nnbc sweep``: run (or resume) every point of a sweep file and write its tables and
    plots."""
    from nnbc.errors import InputError
    from nnbc.fileio import check_out_dir
    from nnbc.scenario import budget
    from nnbc.studies.sweep import PartStore, load_spec

    apply_run_options(args)
    if args.scheduler is not None and args.workers is not None:
        raise InputError("--workers and --scheduler exclude each other", source="--scheduler")
    check_extras(args)
    sw = load_spec(args.spec)
    out = Path(args.out) if args.out else Path("nnbc-results") / f"sweep-{Path(args.spec).stem}"
    check_out_dir(out, keep=("parts",), need=2e6 + 2e3 * sw.estimate.get("runs", 0),
                  command=command_line())
    if not args.quiet:
        from nnbc.report.sweep import have_parquet

        est = dict(sw.estimate, seconds=sw.estimate["seconds"] / max(1, args.workers or 1))
        budget.announce(est, f"sweep ({est['points']:,} points)",
                        threshold=0.0 if args.verbose else budget.ANNOUNCE_SECONDS)
        if not have_parquet():
            print(f"  note: pyarrow is not installed: no runs.parquet ({EXTRA})",
                  file=sys.stderr)
    workers = args.workers if args.workers is not None else 1
    try:
        s = sweep_and_write(sw, out, workers=workers, scheduler=args.scheduler,
                      progress=not args.quiet, command=command_line())
    except (OSError, TimeoutError) as exc:
        if args.scheduler is not None and "connect" in str(exc).lower():
            raise InputError(f"cannot reach the Dask scheduler {args.scheduler} "
                             f"({' '.join(str(exc).split())}); is it running? (nothing was "
                             "run)", source="--scheduler") from None
        raise
    except KeyboardInterrupt as exc:
        from nnbc.cli import interrupt

        code = interrupt.status(exc)
        interrupt.calm()
        n = len(PartStore(out).load())
        how = "" if code == 130 else f" by {interrupt.name(code - 128)}"
        print(f"nnbc sweep: interrupted{how}; {n} finished rows kept in {out}/parts "
              "(rerun the same command to resume)", file=sys.stderr)
        return code
    rate = f", {s['runs_per_second']:.1f} runs/s" if s["runs_per_second"] else ""
    files = ", ".join(s.get("written", [])) or "nothing new"
    print(f"{s['new_runs']} runs in {s['seconds']:.1f} s{rate} "
          f"({s['skipped_runs']} already done); {s.get('runs', 0)} rows in {out}/ ({files})")
    return 0


def add_parser(subparsers) -> None:
    """Register ``nnbc sweep`` and its options."""
    r = subparsers.add_parser(
        "sweep", help="run a parameter sweep (grid or random) over scenario parameters",
        description="Run every point of a sweep file (see nnbc.studies.sweep) over local "
                    "processes or a Dask scheduler; one row per run in runs.csv (and "
                    "runs.parquet with pyarrow), summary plots; interrupted sweeps resume. "
                    f"Progress bar, Parquet and --scheduler need the sweep extra: {EXTRA}.")
    r.add_argument("spec", help="sweep TOML file")
    r.add_argument("--out", default=None, help="output folder "
                   "(default: nnbc-results/sweep-<file stem>)")
    r.add_argument("--scheduler", default=None,
                   help="address of a running Dask distributed scheduler "
                        "(e.g. tcp://127.0.0.1:8786; needs the sweep extra)")
    add_run_options(r, workers_help="local worker processes (default 1: in this process)")
    r.set_defaults(func=cmd_sweep)


def sweep_and_write(sw, out, workers: int = 1, scheduler: str | None = None,
                    progress: bool = True, max_tasks: int | None = None,
                    command: str = "nnbc sweep") -> dict:
    """:func:`nnbc.studies.sweep.run_sweep`, then (when complete) the tables and plots,
    swapped into ``out`` as a whole with the resume state ``parts/``."""
    from nnbc.fileio import OutputTransaction, check_out_dir
    from nnbc.report.sweep import write_outputs
    from nnbc.studies import sweep as study

    out = check_out_dir(Path(out), keep=("parts",))
    summary = study.run_sweep(sw, out, workers=workers, scheduler=scheduler,
                              progress=progress, max_tasks=max_tasks)
    rows = summary.pop("rows")
    if rows is not None:
        with OutputTransaction(out, command, keep=("parts",)) as tx:
            summary["written"] = write_outputs(sw, rows, tx.path, summary)
    return summary
