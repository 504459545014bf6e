"""``nnbc identify``: Hammerstein-Wiener identification from test data.

Bad input prints one line ``nnbc identify: error: <file or option>: <key>: <reason>`` on stderr
and exits 2 with the output folder unchanged; the outputs are one output transaction
(:class:`nnbc.fileio.OutputTransaction`: built in a temporary sibling folder with a
``manifest.json``, swapped in whole, docs/outputs.md).
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from pathlib import Path

from nnbc.errors import InputError


def _int_list(text: str) -> list[int]:
    try:
        return [int(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers, got {text!r}") from None


def _str_list(text: str) -> list[str]:
    return [v for v in text.replace(",", " ").split() if v]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``identify`` subcommand to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "identify", help="identify a Hammerstein-Wiener actuator model from test data",
        description="Fit input nonlinearity -> OE(nb, nf, nk) -> output nonlinearity by "
                    "minimising the simulation error (initial states and offsets "
                    "estimated); or --search the structure on the estimation data. Writes "
                    "model.toml (loadable by nnbc run), identify.json, summary.md, "
                    "simulated.csv, fit.png and manifest.json.")
    p.add_argument("data", nargs="+", metavar="DATA",
                   help="estimation data file(s): .csv (with header), .mat or .npz; each "
                        "is a separate experiment with its own initial state")
    p.add_argument("--validate", action="append", default=[], metavar="FILE",
                   help="separate validation experiment (repeatable); then DATA estimate "
                        "wholly unless --split is given")
    p.add_argument("--input", required=True, metavar="COL", help="input column/variable")
    p.add_argument("--output", required=True, metavar="COL", help="output column/variable")
    p.add_argument("--ts", required=True, type=float, metavar="SECONDS", help="sample time")
    p.add_argument("--time", default="auto", metavar="COL|none",
                   help="time column/variable of every data file, checked to increase "
                        "strictly in steps of --ts (default: a column named t, time or "
                        "time_s if there is one; none: no check)")
    p.add_argument("--split", default=None, metavar="N|FRACTION",
                   help="estimation length of the last DATA file: a fraction in (0, 1] or a "
                        "number of samples; the rest validates (default 0.5, or 1 with "
                        "--validate)")
    p.add_argument("--input-nl", default="deadzone",
                   help="none, deadzone, saturation, pwlN, polyN (default deadzone)")
    p.add_argument("--orders", type=int, nargs=3, default=(2, 3, 3),
                   metavar=("NB", "NF", "NK"), help="linear block orders (default 2 3 3)")
    p.add_argument("--output-nl", default="poly2",
                   help="none, polyN, pwlN, saturation (default poly2)")
    p.add_argument("--integrator", action="store_true",
                   help="constrain the linear block to contain a pole at z = 1")
    p.add_argument("--search", action="store_true",
                   help="search the structure on the estimation data (ignores --input-nl, "
                        "--orders, --output-nl)")
    p.add_argument("--criterion", default="aic", choices=("aic", "bic"),
                   help="search criterion on the estimation data (default aic)")
    p.add_argument("--search-inputs", type=_str_list,
                   default=["none", "deadzone", "saturation", "poly3", "poly5", "pwl5"],
                   metavar="LIST", help="input nonlinearities searched (comma separated)")
    p.add_argument("--search-outputs", type=_str_list,
                   default=["poly1", "poly3", "pwl5", "saturation"], metavar="LIST",
                   help="output nonlinearities searched")
    p.add_argument("--search-nb", type=_int_list, default=[1, 2, 3], metavar="LIST")
    p.add_argument("--search-nf", type=_int_list, default=[1, 2, 3], metavar="LIST")
    p.add_argument("--search-nk", type=_int_list, default=[0, 1, 2], metavar="LIST")
    p.add_argument("--search-keep", type=int, default=3, metavar="K",
                   help="linear blocks carried from stage 1 to stage 2 (default 3)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes for --search (default: all local cores)")
    p.add_argument("--starts", type=int, default=4, help="number of starts (default 4)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--max-nfev", type=int, default=400,
                   help="evaluation budget of the refined starts (default 400)")
    p.add_argument("--no-strict", action="store_true",
                   help="keep a fit that stopped on its budget, and data whose time "
                        "steps are not --ts, with a warning instead of refusing them")
    p.add_argument("--no-offsets", action="store_true",
                   help="do not estimate input/output offsets")
    p.add_argument("--initial-state", choices=("auto", "estimate", "zero"), default="auto",
                   help="initial state of each estimation experiment: estimate, zero "
                        "(record starting at rest), auto = estimate except with "
                        "--integrator (default)")
    p.add_argument("--validation-state", choices=("steady", "zero", "estimate"),
                   default="steady",
                   help="initial state of a separate validation file: steady state for its "
                        "first input (default), zero, or estimated from its output")
    p.add_argument("--units", nargs=2, default=(None, None), metavar=("IN", "OUT"),
                   help="units of input and output for the figure, e.g. --units V bar")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", default="identify-out", metavar="DIR",
                   help="output directory (default identify-out)")
    p.set_defaults(func=run_cli)
    return p


def _summary_md(s: dict, cmd: str, ranking_md: str | None, out_unit: str | None = None,
                output: str = "output") -> str:
    from nnbc.report.identify import unit_of

    def f(v, fmt=".3f"):
        return "-" if v is None else format(v, fmt)

    unit = unit_of(out_unit)
    lines = [f"# Identification: {s['structure']}", "", f"Command: `{cmd}`", "",
             "| measure | estimation | validation |", "|---|---|---|",
             f"| fit % | {f(s['estimation_fit_percent'])} | "
             f"{f(s['validation_fit_percent'])} |",
             f"| RMS error [{unit}] | {f(s['estimation_rms'], '.6g')} | "
             f"{f(s['validation_rms'], '.6g')} |", "",
             f"RMS error: of measured minus simulated {output}, in the {output} column's "
             + ("own units (no --units given)" if not out_unit else f"unit {out_unit}")
             + ".", "",
             "![measured and simulated output, residual, zoom](fit.png)", "",
             "| segment | source | first sample | samples | fit % | initial state |",
             "|---|---|---|---|---|---|"]
    for g in s["segments"]:
        lines.append(f"| {g['role']} | {g['source']} | {g['first_sample']} | {g['n']} | "
                     f"{f(g['fit_percent'])} | {g['initial_state']} |")
    o = s["offsets"]
    lines += ["", f"Input offset: {f(o['input_offset'], '.6g')}; output offset: "
              f"{f(o['output_offset'], '.6g')}" + (f" ({o['note']})" if o["note"] else "")]
    if s["deadzone_edges"]:
        a, b = s["deadzone_edges"]
        lines.append(f"Dead-zone edges: a = {a:.6g}, b = {b:.6g}")
    if s["output_rails"]:
        lines.append(f"Output rails: {s['output_rails'][0]:.6g}, {s['output_rails'][1]:.6g}")
    lines.append(f"Largest pole modulus: {f(s['max_pole_modulus'], '.6g')}; converged: "
                 f"{s['converged']} ({s['message']}, {s['nfev']} evaluations)")
    if s["warnings"]:
        lines += ["", "## Warnings", ""] + [f"- {w}" for w in s["warnings"]]
    if ranking_md:
        lines += ["", "## Structure search (estimation data only)", "", ranking_md]
    return "\n".join(lines) + "\n"


def _command_line(args) -> str:
    argv = sys.argv[1:]
    if "identify" in argv:
        return "nnbc " + " ".join(shlex.quote(a) for a in argv[argv.index("identify"):])
    return ("nnbc identify " + " ".join(shlex.quote(str(p)) for p in args.data)
            + f" --input {shlex.quote(args.input)} --output {shlex.quote(args.output)}"
            + f" --ts {args.ts:g}")


def run_cli(args) -> int:
    """Run ``nnbc identify``; returns the exit status (2 on any error, nothing written)."""
    from nnbc.fileio import (
        OutputTransaction,
        atomic_write_bytes,
        atomic_write_text,
        check_out_dir,
        to_json,
    )
    from nnbc.identify.data import load_record, plan
    from nnbc.identify.estimate import IdentificationError, Options, evaluate, fit_structure
    from nnbc.identify.results import simulated_csv
    from nnbc.identify.search import ranking_table, search
    from nnbc.identify.structures import Structure, parse_nl
    from nnbc.model.plant import model_to_toml
    from nnbc.parallel import default_workers
    from nnbc.report.identify import figure_png, fit_figure

    out = Path(args.out)
    try:
        check_out_dir(out)
        if not (math.isfinite(args.ts) and args.ts > 0):
            raise InputError(f"sample time must be positive, got {args.ts}", source="--ts")
        if args.workers is not None and args.workers < 1:
            raise InputError(f"must be at least 1, got {args.workers}", source="--workers")
        opts = Options(n_starts=args.starts, seed=args.seed, max_nfev=args.max_nfev,
                       strict=not args.no_strict, offsets=not args.no_offsets,
                       init_state=(args.initial_state == "estimate"
                                   or (args.initial_state == "auto" and not args.integrator)),
                       val_state=args.validation_state)
        if not args.search:
            parse_nl(args.input_nl, "input")
            parse_nl(args.output_nl, "output")
            st = Structure(*args.orders, args.input_nl, args.output_nl, args.integrator)
        records, vals = ([load_record(p, args.input, args.output, ts=args.ts, time=args.time,
                                      strict=opts.strict) for p in files]
                         for files in (args.data, args.validate))
        data_warnings = [w for r in records + vals for w in r.warnings]
        est, full, val = plan(records, args.split, vals)
        ranking_md, search_res = None, None
        name = f"identified-{Path(args.data[0]).stem}"
        if args.search:
            search_res = search(est, opts, inputs=args.search_inputs,
                                outputs=args.search_outputs, nb=args.search_nb,
                                nf=args.search_nf, nk=args.search_nk,
                                integrator=args.integrator, criterion=args.criterion,
                                keep=args.search_keep,
                                workers=args.workers or default_workers(),
                                progress=not args.quiet)
            fit = search_res.best
            st = fit.structure
            ranking_md = ranking_table(search_res)
        else:
            fit = fit_structure(est, st, opts)
        if not fit.stable:
            raise IdentificationError(f"{st.label()}: unstable fit (pole modulus "
                                      f"{fit.max_pole:.6g}); try other --orders or another "
                                      f"structure")
        if fit.budget_hit and opts.strict:
            raise IdentificationError(
                f"{st.label()}: the optimiser stopped on its budget ({fit.nfev} evaluations) "
                f"before converging; raise --max-nfev or pass --no-strict to keep the fit")
        res = evaluate(fit, est, full, val, args.ts, opts, name=name)
        res.warnings = data_warnings + (search_res.warnings if search_res else []) + \
            res.warnings
        s = res.summary()
        cmd = _command_line(args)
        s.update({"data": [str(p) for p in args.data], "validation_data":
                  [str(p) for p in args.validate], "input": args.input,
                  "output": args.output, "units": list(args.units), "ts": args.ts,
                  "time_columns": [r.time_column for r in records + vals],
                  "command": cmd})
        if search_res is not None:
            s["search"] = {"criterion": search_res.criterion,
                           "elapsed_s": search_res.elapsed,
                           "ranking": [c.as_dict() for c in search_res.ranking]}
        fit_table = {k: v for k, v in s.items() if isinstance(v, (int, float, str, bool))
                     and v is not None}
        toml = model_to_toml(res.model, extra={"fit": fit_table})
        png = figure_png(fit_figure(res, args.input, args.output, tuple(args.units)))
        files = {"model.toml": toml, "identify.json": to_json(s, indent=2) + "\n",
                 "summary.md": _summary_md(s, cmd, ranking_md, args.units[1], args.output),
                 "simulated.csv": simulated_csv(res, args.input, args.output),
                 "fit.png": png}
        with OutputTransaction(out, cmd) as tx:
            for fname, content in files.items():
                if isinstance(content, bytes):
                    atomic_write_bytes(tx.path / fname, content)
                else:
                    atomic_write_text(tx.path / fname, content)
    except (ValueError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"nnbc identify: error: {msg}", file=sys.stderr)
        return 2
    for w in res.warnings:
        print(f"nnbc identify: warning: {w}", file=sys.stderr)
    fv = s["validation_fit_percent"]
    print(f"nnbc identify: {s['structure']}: fit {s['estimation_fit_percent']:.2f} % "
          f"(estimation)" + (f", {fv:.2f} % (validation), RMS {s['validation_rms']:.4g}"
                             if fv is not None else "")
          + f"; wrote {out}/ (model.toml, identify.json, summary.md, simulated.csv, fit.png, "
          "manifest.json)")
    return 0
