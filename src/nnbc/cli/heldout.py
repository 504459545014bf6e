"""``nnbc heldout``: the held-out evaluation suite (docs/heldout.md); its output folder is
one :class:`nnbc.fileio.OutputTransaction` (docs/outputs.md)."""

from __future__ import annotations

from pathlib import Path

from nnbc.errors import InputError


def estimate(seeds: int, quick: bool, names, workers: int) -> dict:
    """Peak memory [bytes] and time of the suite (``nnbc.scenario.budget``'s model): per
    worker its largest task (a family x compensator x noise with every zone and seed in
    lanes; a flight with every seed), plus the traces kept for the figures."""
    from nnbc.compensators import COMPENSATORS
    from nnbc.scenario import budget
    from nnbc.studies import heldout as h

    ts = 1e-4
    lanes_z = len(h.ZONES) * seeds
    task, kept, seconds, runs = 0.0, 0.0, 0.0, 0
    for fam, (_, dur, _) in h.FAMILIES.items():
        d = (8.0 if fam == "staircase" else 6.0) if quick else dur
        n = d / ts
        for c in names:
            ns = budget._ns(COMPENSATORS[c])
            for noise in h.NOISES.values():
                t = (n * budget.INPUT_BYTES * (1 + len(h.ZONES))
                     + lanes_z * n / h.DECIM * budget.LOG_BYTES + (lanes_z * n * 8 if noise else 0))
                task = max(task, t)
                seconds += lanes_z * n * ns
                runs += lanes_z
            kept += len(h.ZONES) * n / h.DECIM * budget.TRACE_BYTES
    n = (60.0 if quick else 600.0) / ts
    for c in h.FLIGHT_COMPS:
        if c in names:
            task = max(task, n * budget.INPUT_BYTES * 2 + seeds * n / h.DECIM * budget.LOG_BYTES)
            seconds += seeds * n * budget._ns(COMPENSATORS[c])
            runs += seeds
    runs += 6 * seeds * len(names)
    w = max(1, workers)
    return {"bytes": budget.BASE_BYTES + w * task + kept, "seconds": seconds / w, "runs": runs}


def cmd_heldout(args) -> int:
    """``nnbc heldout``: run the held-out suite and write its report."""
    from nnbc.cli.common import apply_run_options, command_line
    from nnbc.fileio import OutputTransaction, check_out_dir
    from nnbc.parallel import default_workers
    from nnbc.report.heldout import write_report
    from nnbc.scenario import budget
    from nnbc.studies.heldout import run_suite

    apply_run_options(args)
    if args.seeds < 1:
        raise InputError(f"must be at least 1, got {args.seeds}", source="--seeds")
    workers = default_workers() if args.workers is None else args.workers
    if workers < 1:
        raise InputError(f"must be at least 1, got {workers}", source="--workers")
    comps = ([c.strip() for c in args.compensators.split(",") if c.strip()]
             if args.compensators else None)
    if comps is not None and not comps:
        raise InputError("expected a comma-separated list of names", source="--compensators")
    from nnbc.compensators import COMPENSATORS

    names = comps or list(COMPENSATORS)
    unknown = [c for c in names if c not in COMPENSATORS]
    if unknown:
        raise InputError(f"unknown compensator {unknown[0]!r} (known: "
                         f"{', '.join(COMPENSATORS)})", source="--compensators")
    budget.check(estimate(args.seeds, args.quick, names, workers), source="--seeds", key=None,
                 hint="use fewer --seeds, --quick, fewer --workers or fewer --compensators")
    # a foreign folder is refused (and the folder locked) before the suite runs
    out = check_out_dir(Path(args.out), need=20e6, command=command_line())
    cmd = ("nnbc heldout" + (" --quick" if args.quick else "") + f" --seeds {args.seeds}"
           + (f" --compensators {','.join(comps)}" if comps else ""))
    data = run_suite(seeds=args.seeds, workers=workers, quick=args.quick, quiet=args.quiet,
                     compensators=comps)
    with OutputTransaction(out, command_line()) as tx:
        res = write_report(tx.path, data, command=cmd)
    met = sum(bool(c["ok"]) for c in res["targets"])
    n = len(data["records"]) + len(data["flights"]) + len(data["paper"])
    print(f"{n} runs in {data['elapsed']:.1f} s; nn-zone meets {met} of "
          f"{len(res['targets'])} target checks; results in {out}/ (heldout.md, "
          "figures, CSV/JSON tables, manifest.json)")
    return 0


def add_parser(sub) -> None:
    """Register ``nnbc heldout`` and its options."""
    r = sub.add_parser("heldout", help="held-out evaluation: references nobody tuned to",
                       description="Every compensator on random staircases, multisines and a "
                                   "small slow triangle, with the true zone shifted by "
                                   "+-0.08 or its width scaled by 0.6 / 1.5, without and "
                                   "with 1e-3 LVDT noise, over several seeds; 10-minute "
                                   "flights; the paper's experiments. Writes heldout.md, "
                                   "figures and CSV/JSON tables.")
    r.add_argument("--out", default="nnbc-results/heldout",
                   help="output folder (default: %(default)s)")
    r.add_argument("--seeds", type=int, default=5,
                   help="seeds per case (default %(default)s)")
    r.add_argument("--workers", type=int, default=None,
                   help="local processes (default: all cores)")
    r.add_argument("--compensators", default=None,
                   help="comma-separated subset of the registered compensators")
    r.add_argument("--quick", action="store_true",
                   help="shortened references and 60 s flights (a smoke test, not the suite)")
    r.add_argument("--quiet", action="store_true", help="no progress line")
    from nnbc.cli.common import add_memory_option

    add_memory_option(r)
    r.set_defaults(func=cmd_heldout)
