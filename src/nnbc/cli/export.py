"""``nnbc export-c`` and ``nnbc verify-c``: the controller as C99, and its
software-in-the-loop verification (docs/embedded.md)."""

from __future__ import annotations

from pathlib import Path

from nnbc.errors import InputError

#: the scalar types of the export (``nnbc.export.c.REALS``)
REALS = ("double", "float")


def _scenario(arg: str):
    from nnbc.scenario.spec import default, load

    if arg == "paper":
        return default()
    path = Path(arg)
    if not path.is_file():
        raise InputError("neither a scenario file nor the built-in name 'paper'", source=arg)
    return load(path)


#: Peak memory of generating the C [bytes] beyond the process's: the sources as text and
#: the scenario's compensator built once (measured well below 10 MB for every
#: registered compensator).
EXPORT_BYTES = 20e6


def cmd_export_c(args) -> int:
    """``nnbc export-c``: write the C controller, its header, test vectors and info into
    ``--out``."""
    from nnbc.cli.common import apply_run_options, command_line
    from nnbc.export.c import generate, write_export
    from nnbc.fileio import check_out_dir
    from nnbc.scenario import budget

    apply_run_options(args)
    out = check_out_dir(Path(args.out), need=1e6, command=command_line())
    scn = _scenario(args.scenario)  # its durations are checked against the limit
    budget.check({"bytes": budget.BASE_BYTES + EXPORT_BYTES, "seconds": 0.0, "runs": 0},
                 source=None, key=None, hint="raise --max-memory")
    files = generate(scn, args.compensator, args.real, args.seed)  # validates everything
    write_export(files, out, command=command_line())
    size = files["nnbc_export.json"]
    import json

    info = json.loads(size)
    print(f"exported {args.compensator} (seed {args.seed}, {args.real}) of scenario "
          f"{scn.name} to {out}/: {', '.join(files)}, manifest.json; "
          f"{info['flops_per_step']['total']} flops per step")
    return 0


def export_scenario(info: dict):
    """The scenario an export was generated from, rebuilt from the scenario document
    stored in its ``nnbc_export.json`` (a later edit of the file does not change what is
    verified; relative paths resolve beside the original file)."""
    from nnbc.scenario.spec import build, default

    scn_info = info.get("scenario") or {}
    src = scn_info.get("source", "") or ""
    doc = scn_info.get("doc")
    if not isinstance(doc, dict):
        return default()
    base = Path(src).parent if src and not src.startswith("<") else None
    return build(doc, source=src or "<export>", base_dir=base)


def verify_estimate(scn, long_seconds: float) -> tuple[dict, str, str | None]:
    """Peak memory of ``verify-c`` [bytes] and the source and key that make it big: the
    largest case (an experiment, or the ``--long`` pulse train) is held at once as
    inputs, the compiled Python kernel's full logs and the C run's logs."""
    import math

    from nnbc.scenario import budget

    ts = scn.plant.ts
    per = budget.INPUT_BYTES + 3 * budget.LOG_BYTES
    cases = {f"experiments.{e.name}.duration": e.duration for e in scn.experiments.values()}
    worst = max(cases, key=cases.get)
    n = cases[worst] / ts
    source, key = scn.source, worst
    n_long = long_seconds / ts if long_seconds > 0 else 0.0
    if n_long > n:
        n, source, key = n_long, "--long", None
    nbytes = budget.BASE_BYTES + n * per
    return ({"bytes": nbytes if math.isfinite(nbytes) else math.inf, "seconds": 0.0,
             "runs": len(cases) * len(scn.conditions) + (1 if n_long else 0)}, source, key)


def cmd_verify_c(args) -> int:
    """``nnbc verify-c``: compile an export and run it in the loop against the kernel (SIL);
    exit 1 on a mismatch."""
    from nnbc.cli.common import apply_run_options, command_line, warn
    from nnbc.export.sil import read_info, verify
    from nnbc.fileio import check_out_file, real_target
    from nnbc.scenario import budget

    apply_run_options(args)
    if not (args.long >= 0):
        raise InputError(f"must be >= 0 seconds, got {args.long}", source="--long")
    scn = export_scenario(read_info(args.dir))
    est, source, key = verify_estimate(scn, args.long)
    budget.check(est, source=source, key=key,
                 hint="use a shorter --long or shorter experiments")
    rep = real_target(args.report) if args.report else Path(args.dir) / "verification.md"
    if rep.parent.resolve() == Path(args.dir).resolve():
        from nnbc.fileio import claim

        claim(Path(args.dir), flag="DIR", command=command_line())  # before the compile
    else:  # a report outside the export folder: two single files, never over a user's
        for p in (rep, rep.with_suffix(".json")):
            check_out_file(p, "--report", force=args.force, need=1e6, command=command_line())
    warn(args, scn)
    rep = verify(args.dir, scn, report=args.report, cc=args.cc, long_seconds=args.long,
                 conditions=args.condition, progress=not args.quiet,
                 command=command_line())
    for r in rep["experiments"]:
        print(f"  {r['experiment']:32s} max|du| = {r['max_abs_du']:.3g}  "
              f"bit-identical u: {'yes' if r['bit_identical_u'] else 'no'}  "
              f"{'pass' if r['pass'] else 'FAIL'}")
    report = Path(args.report) if args.report else Path(args.dir) / "verification.md"
    strict = ("" if "pass_strict" not in rep else
              f"; plain 5 % of the double run: {'yes' if rep['pass_strict'] else 'no'}")
    print(f"{'PASS' if rep['pass'] else 'FAIL'} ({rep['real']}{strict}); report: {report}")
    return 0 if rep["pass"] else 1


def add_parser(sub) -> None:
    """Register ``export-c`` and ``verify-c`` (building the parser imports no kernel:
    ``REALS`` is repeated here and a test checks it equals ``nnbc.export.c.REALS``)."""
    r = sub.add_parser("export-c", help="generate the controller of one loop as C99",
                       description="Generate nnbc_ctrl.h / nnbc_ctrl.c (and a README): the "
                                   "lead, the compensator with its learning law and the "
                                   "command limits of one loop, with the designed constants "
                                   "and the seeded initial weights baked in.")
    r.add_argument("scenario", help="scenario TOML file, or 'paper' (the built-in one)")
    r.add_argument("--compensator", required=True, help="compensator name of the scenario")
    r.add_argument("--real", choices=REALS, default="double",
                   help="scalar type (default %(default)s)")
    r.add_argument("--seed", type=int, default=0,
                   help="seed of the initial weights (default 0: the draw of nnbc run seed 0)")
    r.add_argument("--out", required=True, help="output folder")
    from nnbc.cli.common import add_memory_option

    add_memory_option(r)
    r.set_defaults(func=cmd_export_c)

    r = sub.add_parser("verify-c", help="software-in-the-loop check of an export",
                       description="Compile an export-c folder with the host compiler, "
                                   "close the loop with nnbc's plant and compare with the "
                                   "compiled Python kernel on the scenario's experiments "
                                   "and a long pulse train; write verification.md/.json. "
                                   "Exit status 1 if a target is missed.")
    r.add_argument("dir", help="folder written by nnbc export-c")
    r.add_argument("--cc", default=None, help="host C compiler (default $CC or cc)")
    r.add_argument("--long", type=float, default=60.0,
                   help="seconds of the repeated pulse train (default %(default)s; 0: none)")
    r.add_argument("--condition", action="append", default=None,
                   help="only this condition (repeatable; default: all)")
    r.add_argument("--report", default=None,
                   help="report path (default DIR/verification.md, and .json)")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    from nnbc.cli.common import add_force_option, add_memory_option

    add_force_option(r, "an existing --report file (and its .json)")
    add_memory_option(r)
    r.set_defaults(func=cmd_verify_c)
