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
    p.add_argument("--criterion", default="holdout",
                   choices=("blocks", "holdout", "aic", "bic"),
                   help="search criterion: holdout = simulation error on estimation data "
                        "the fit did not use (default: the last --holdout of one record, "
                        "or leave one record out with several); blocks = mean simulation "
                        "error over --blocks contiguous held-back blocks (several records: "
                        "leave one out), the simplest structure within one standard "
                        "error of the best; aic/bic of the fit")
    p.add_argument("--holdout", type=float, default=0.25, metavar="FRACTION",
                   help="held-back tail of a single estimation record (default 0.25)")
    p.add_argument("--blocks", type=int, default=4, metavar="K",
                   help="held-back blocks of a single estimation record for --criterion "
                        "blocks (default 4)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted --search from the search.json in --out")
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
    p.add_argument("--init-window", type=int, default=0, metavar="N",
                   help="estimate each validation segment's initial state from its first N "
                        "samples only (model fixed) and leave them out of the metrics")
    p.add_argument("--decimate", type=int, default=1, metavar="K",
                   help="keep every K-th sample after an anti-alias filter "
                        "(scipy.signal.decimate: order-8 Chebyshev I, zero phase); the "
                        "sample time becomes K --ts")
    p.add_argument("--detrend", action="store_true",
                   help="subtract the estimation data's mean input and output from every "
                        "record (the model is then in deviations from them)")
    p.add_argument("--max-memory", default=None, metavar="SIZE",
                   help="refuse a job estimated to need more memory (default: half the "
                        "available memory), e.g. 2G")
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
    if s.get("preprocessing"):
        lines += ["", "Preprocessing: " + "; ".join(s["preprocessing"]) + "."]
    sr = s.get("search")
    if sr:
        how = ("simulation error on held-back estimation data (" + sr["holdout"] + ")"
               if sr["criterion"] in ("holdout", "blocks") else sr["criterion"].upper()
               + " of the estimation fit")
        lines += ["", f"Selection: ranked by {how}; {sr['refit']}; the validation data "
                  "were used only to score the result (and to refuse a candidate whose "
                  "simulation diverges on them, listed in the warnings)."]
    if ranking_md:
        lines += ["", "## Structure search (estimation data only)", "", ranking_md,
                  "", "Every candidate: search.csv."]
    return "\n".join(lines) + "\n"


def _command_line(args) -> str:
    argv = sys.argv[1:]
    if "identify" in argv:
        return "nnbc " + " ".join(shlex.quote(a) for a in argv[argv.index("identify"):])
    return ("nnbc identify " + " ".join(shlex.quote(str(p)) for p in args.data)
            + f" --input {shlex.quote(args.input)} --output {shlex.quote(args.output)}"
            + f" --ts {args.ts:g}")


#: Memory model of a fit (the size guard): bytes per sample read (the CSV text and its
#: parsed columns), and per sample and parameter of a fit (the Jacobian and the copies
#: least_squares makes of it), per worker.
READ_BYTES = 400
FIT_BYTES = 8 * 6
BASE_BYTES = 300e6


def _check_memory(args) -> None:
    """Refuse, before any file is read, a job whose estimated memory passes the limit."""
    from nnbc.identify.data import count_samples
    from nnbc.scenario import budget

    if args.max_memory is not None:
        budget.set_limit(budget.parse_size(args.max_memory))
    files = list(args.data) + list(args.validate)
    counts = [(f, count_samples(f)) for f in files]
    n = sum(c for _, c in counts)
    if n == 0:
        return
    workers = (args.workers or 1) if args.search else 1
    p = 40 if args.search else 30
    need = BASE_BYTES + n * READ_BYTES + n * p * FIT_BYTES * workers
    if need > budget.limit():
        big = max(counts, key=lambda t: t[1])[0]
        raise InputError(f"{n:,} samples in {len(files)} file(s) need about "
                         f"{budget.human(need)} for identify ({workers} worker(s), up to "
                         f"{p} parameters; limit --max-memory {budget.human(budget.limit())}"
                         f"); use --decimate K, shorter records or fewer --workers",
                         source=str(big))


def _prepare(records, vals, est_n, args):
    """--decimate and --detrend (the estimation data's means), applied to every record."""
    import numpy as np

    from nnbc.identify.data import Record

    notes = []
    out = [records, vals]
    if args.decimate > 1:
        from scipy.signal import decimate

        k = int(args.decimate)
        for lst in out:
            for i, r in enumerate(lst):
                if r.n < 30 * k:
                    raise InputError(f"{r.n} samples are too few to decimate by {k}",
                                     source=r.source, key="--decimate")
                lst[i] = Record(decimate(r.u, k, ftype="iir", zero_phase=True),
                                decimate(r.y, k, ftype="iir", zero_phase=True), r.source,
                                r.time_column, list(r.warnings))
        notes.append(f"decimated by {k} (scipy.signal.decimate: order-8 Chebyshev I "
                     f"anti-alias filter, zero phase): sample time {k * args.ts:g}")
    if args.detrend:
        u_m = float(np.mean(np.concatenate([r.u[:n] for r, n in zip(records, est_n, strict=True)])))
        y_m = float(np.mean(np.concatenate([r.y[:n] for r, n in zip(records, est_n, strict=True)])))
        for lst in out:
            for i, r in enumerate(lst):
                lst[i] = Record(r.u - u_m, r.y - y_m, r.source, r.time_column,
                                list(r.warnings))
        notes.append(f"detrended: the estimation means (input {u_m:.6g}, output "
                     f"{y_m:.6g}) subtracted from every record; the model is in deviations")
    return out[0], out[1], notes


def _write(out, cmd, files: dict):
    from nnbc.fileio import OutputTransaction, atomic_write_bytes, atomic_write_text

    with OutputTransaction(out, cmd) as tx:
        for fname, content in files.items():
            if isinstance(content, bytes):
                atomic_write_bytes(tx.path / fname, content)
            else:
                atomic_write_text(tx.path / fname, content)


def _load_resume(out: Path, fp: str) -> dict:
    import json

    from nnbc.identify.search import Candidate

    f = out / "search.json"
    if not f.is_file():
        raise InputError(f"no search.json in {out} to resume from", source="--resume")
    try:
        d = json.loads(f.read_text())
        if d.get("fingerprint") != fp:
            raise InputError(f"the search in {out} was run on other data or with other "
                             f"settings; drop --resume or use another --out",
                             source="--resume")
        cands = [Candidate.from_dict(c) for c in d["candidates"]]
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise InputError(f"{f}: unreadable search state ({exc})", source="--resume") from None
    return {c.structure.label(): c for c in cands}


def _search_files(search_res, fp: str, header: str) -> dict:
    from nnbc.fileio import to_json
    from nnbc.identify.search import ranking_table, search_csv

    state = {"fingerprint": fp, "criterion": search_res.criterion,
             "holdout": search_res.holdout, "interrupted": search_res.interrupted,
             "rejected": [list(r) for r in search_res.rejected],
             "candidates": [c.as_dict() for c in search_res.ranking]}
    md = header + "\n\n## Structure search (estimation data only)\n\n" + \
        ranking_table(search_res, top=len(search_res.ranking))
    return {"search.csv": search_csv(search_res), "search.json": to_json(state, indent=1)
            + "\n", "summary.md": md}


def run_cli(args) -> int:
    """Run ``nnbc identify``; returns the exit status (2 on any error, nothing written).
    ``--max-memory`` holds for this command only (the limit is reset afterwards)."""
    try:
        return _run(args)
    finally:
        if args.max_memory is not None:
            from nnbc.scenario import budget

            budget.set_limit(None)


def _run(args) -> int:
    from nnbc.fileio import check_out_dir, to_json
    from nnbc.identify.data import estimation_length, load_record, plan
    from nnbc.identify.estimate import IdentificationError, Options, evaluate, fit_structure
    from nnbc.identify.results import simulated_csv
    from nnbc.identify.search import fingerprint, ranking_table, refit_and_check, search
    from nnbc.identify.structures import Structure, parse_nl
    from nnbc.model.plant import model_to_toml
    from nnbc.parallel import default_workers
    from nnbc.report.identify import figure_png, fit_figure

    out = Path(args.out)
    search_res = None
    cmd = _command_line(args)
    try:
        check_out_dir(out)
        if not (math.isfinite(args.ts) and args.ts > 0):
            raise InputError(f"sample time must be positive, got {args.ts}", source="--ts")
        if args.workers is not None and args.workers < 1:
            raise InputError(f"must be at least 1, got {args.workers}", source="--workers")
        if args.decimate < 1:
            raise InputError(f"must be at least 1, got {args.decimate}", source="--decimate")
        if args.resume and not args.search:
            raise InputError("needs --search", source="--resume")
        opts = Options(n_starts=args.starts, seed=args.seed, max_nfev=args.max_nfev,
                       strict=not args.no_strict, offsets=not args.no_offsets,
                       init_state={"estimate": True, "zero": False}.get(args.initial_state),
                       val_state=args.validation_state, init_window=args.init_window)
        if not args.search:
            parse_nl(args.input_nl, "input")
            parse_nl(args.output_nl, "output")
            st = Structure(*args.orders, args.input_nl, args.output_nl, args.integrator)
        if args.search:
            args.workers = args.workers or default_workers()
        _check_memory(args)
        records, vals = ([load_record(p, args.input, args.output, ts=args.ts, time=args.time,
                                      strict=opts.strict) for p in files]
                         for files in (args.data, args.validate))
        data_warnings = [w for r in records + vals for w in r.warnings]
        ts = args.ts * max(1, args.decimate)
        prep_notes = []
        if args.decimate > 1 or args.detrend:
            est0, _, _ = plan(records, args.split, vals)
            records, vals, prep_notes = _prepare(records, vals, [r.n for r in est0], args)
            if args.decimate > 1 and args.split is not None and float(args.split) > 1:
                args.split = str(estimation_length(records[-1].n * args.decimate,
                                                   args.split) // args.decimate)
        est, full, val = plan(records, args.split, vals)
        ranking_md = None
        name = f"identified-{Path(args.data[0]).stem}"
        if args.search:
            kw = dict(inputs=args.search_inputs, outputs=args.search_outputs,
                      nb=args.search_nb, nf=args.search_nf, nk=args.search_nk)
            integ = True if args.integrator else None
            grid_args = (kw, integ, args.search_keep)
            if args.criterion == "blocks":
                grid_args += (args.blocks,)
            fp = fingerprint(est, opts, args.criterion, args.holdout, grid_args)
            done = _load_resume(out, fp) if args.resume else None
            search_res = search(est, opts, **kw, integrator=integ, criterion=args.criterion,
                                keep=args.search_keep, workers=args.workers,
                                progress=not args.quiet, holdout=args.holdout, done=done,
                                blocks=args.blocks)
            if search_res.interrupted:
                n_ok = len(search_res.ranking)
                _write(out, cmd, _search_files(
                    search_res, fp, f"# Identification: search interrupted\n\nCommand: "
                    f"`{cmd}`\n\n{n_ok} candidates finished; rerun with --resume to "
                    f"continue."))
                print(f"nnbc identify: interrupted; {n_ok} finished candidates written to "
                      f"{out}/search.csv (rerun with --resume to continue)", file=sys.stderr)
                return 130
            try:
                fit, res = refit_and_check(search_res, est, full, val, ts, opts, name=name)
            except IdentificationError as exc:
                _write(out, cmd, _search_files(
                    search_res, fp, f"# Identification: no candidate passed\n\nCommand: "
                    f"`{cmd}`\n\n{exc}"))
                raise
            st = fit.structure
            ranking_md = ranking_table(search_res)
        else:
            fit = fit_structure(est, st, opts)
            if not fit.stable:
                raise IdentificationError(f"{st.label()}: unstable fit (pole modulus "
                                          f"{fit.free_pole:.6g} > 1 - {opts.pole_tol:g}); "
                                          f"try other --orders or another structure")
            if fit.budget_hit and opts.strict:
                raise IdentificationError(
                    f"{st.label()}: the optimiser stopped on its budget ({fit.nfev} "
                    f"evaluations) before converging; raise --max-nfev or pass --no-strict "
                    f"to keep the fit")
            res = evaluate(fit, est, full, val, ts, opts, name=name)
        search_notes = []
        if search_res is not None:
            search_notes = [f"{lab} refused after its refit on all estimation data: {m}"
                            for lab, m in search_res.rejected]
        res.warnings = data_warnings + (search_res.warnings if search_res else []) + \
            search_notes + res.warnings
        s = res.summary()
        s.update({"data": [str(p) for p in args.data], "validation_data":
                  [str(p) for p in args.validate], "input": args.input,
                  "output": args.output, "units": list(args.units), "ts": ts,
                  "time_columns": [r.time_column for r in records + vals],
                  "preprocessing": prep_notes, "init_window": args.init_window,
                  "command": cmd})
        if search_res is not None:
            s["search"] = {"criterion": search_res.criterion, "holdout": search_res.holdout,
                           "elapsed_s": search_res.elapsed,
                           "refit": "the chosen structure refitted on all estimation data",
                           "rejected": [list(r) for r in search_res.rejected],
                           "ranking": [c.as_dict() for c in search_res.ranking]}
        fit_table = {k: v for k, v in s.items() if isinstance(v, (int, float, str, bool))
                     and v is not None}
        toml = model_to_toml(res.model, extra={"fit": fit_table})
        png = figure_png(fit_figure(res, args.input, args.output, tuple(args.units),
                                    heldback=_heldback_mark(search_res, est)))
        files = {"model.toml": toml, "identify.json": to_json(s, indent=2) + "\n",
                 "summary.md": _summary_md(s, cmd, ranking_md, args.units[1], args.output),
                 "simulated.csv": simulated_csv(res, args.input, args.output),
                 "fit.png": png}
        if search_res is not None:
            sf = _search_files(search_res, fp, "")
            files["search.csv"], files["search.json"] = sf["search.csv"], sf["search.json"]
        _write(out, cmd, files)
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
          + f"; wrote {out}/ (" + ", ".join(sorted(files)) + ", manifest.json)")
    return 0


def _heldback_mark(search_res, est):
    """(source, first held-back sample) of a search's held-back tail, for the figure."""
    if search_res is None or search_res.criterion != "holdout" or len(est) != 1:
        return None
    from nnbc.identify.search import folds

    fl = folds(est, search_res.holdout_fraction)
    rec, start, _ = fl[0][1][0]
    return rec.source, start
