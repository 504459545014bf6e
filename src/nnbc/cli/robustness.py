"""``nnbc robustness``: drift, recovery and flight-profile studies (docs/robustness.md)."""

from __future__ import annotations

import sys
from pathlib import Path

from nnbc.cli.common import add_run_options, apply_run_options, command_line


def cmd_robustness(args) -> int:
    """``nnbc robustness``: run the drift, recovery and flight studies and write their
    report."""
    from nnbc.errors import InputError
    from nnbc.fileio import OutputTransaction, check_out_dir
    from nnbc.scenario import budget

    apply_run_options(args)
    if args.seeds < 1:
        raise InputError(f"must be at least 1, got {args.seeds}", source="--seeds")
    out = check_out_dir(Path(args.out), need=10e6, command=command_line())
    from nnbc.progress import Progress
    from nnbc.report.robustness import write_outputs
    from nnbc.studies import robustness as study

    comps, _ = study.registered_compensators()
    est = study.estimate(comps, args.seeds, args.quick)
    budget.check(est, source="--seeds", key=None,
                 hint="use fewer --seeds or --quick (a 60 s flight instead of 600 s)")
    if not args.quiet:
        budget.announce(est, "robustness",
                        threshold=0.0 if args.verbose else budget.ANNOUNCE_SECONDS)
    cmd = "nnbc robustness" + (" --quick" if args.quick else "") + f" --seeds {args.seeds}"
    prog = Progress(est["samples"], "robustness", enabled=not args.quiet, runs=est["runs"])
    res = study.compute(args.seeds, args.quick, progress=prog)
    if not args.quiet:
        print("  writing figures and tables ...", file=sys.stderr, flush=True)
    with OutputTransaction(out, command_line()) as tx:
        write_outputs(res, tx.path, cmd)
    print(f"{res['runs']} runs in {res['elapsed']:.1f} s; results in {out}/ "
          "(robustness.md, offset_sweep/recovery/flight .png .csv .json, manifest.json)")
    return 0


def add_parser(sub) -> None:
    """Register ``nnbc robustness`` and its options."""
    r = sub.add_parser("robustness", help="drift, recovery and flight-profile studies",
                       description="Steady-state error and IAE against the null-bias offset, "
                                   "recovery after a supply-pressure step and a 10-minute "
                                   "flight-like profile with thermal drift, for every "
                                   "registered compensator; writes robustness.md, figures "
                                   "and CSV/JSON tables.")
    r.add_argument("--out", default="nnbc-results/robustness",
                   help="output folder (default: %(default)s)")
    r.add_argument("--seeds", type=int, default=5,
                   help="seeds for the stochastic compensators (default %(default)s)")
    r.add_argument("--quick", action="store_true",
                   help="5 offsets and a 60 s flight instead of 11 and 600 s")
    add_run_options(r, workers=False)
    r.set_defaults(func=cmd_robustness)
