"""Command line: ``nnbc reproduce``, ``nnbc run``, ``nnbc design-lead``.

Errors in the input (scenario files, data, options) print one line on stderr naming the
file and key and exit with status 2; nothing is written before the inputs are validated.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from nnbc import __version__


def _workers(args) -> int:
    from nnbc.parallel import default_workers

    w = getattr(args, "workers", None)
    if w is None:
        return default_workers()
    if w < 1:
        raise ValueError(f"--workers: must be at least 1, got {w}")
    return w


def _run_and_report(scn, out: Path, quiet: bool, long: bool = True, workers: int = 1) -> int:
    from nnbc.parallel import Pool
    from nnbc.report.nn import nn_sections
    from nnbc.report.tables import text_table, write_outputs
    from nnbc.studies.experiments import init_worker, run_scenario

    t0 = time.perf_counter()
    with Pool(workers, init_worker, (scn,)) as pool:
        results = run_scenario(scn, progress=not quiet, traces="seed0", pool=pool)
        extra = nn_sections(results, scn, out, long=long, pool=pool)
        rows = write_outputs(results, out, scn, extra_sections=extra, pool=pool)
    print(text_table(rows))
    n_div = sum(r.diverged for r in results)
    print(f"\n{len(results)} runs in {time.perf_counter() - t0:.1f} s"
          f"{f', {n_div} diverged' if n_div else ''}; results in {out}/ "
          "(report.md, metrics.csv, metrics.json, figures)")
    return 0


def cmd_reproduce(args) -> int:
    from nnbc.studies.scenario import default

    scn = default()
    if args.seeds is not None:
        scn = _with_seeds(scn, args.seeds)
    return _run_and_report(scn, Path(args.out), args.quiet,
                           long=not getattr(args, "no_long", False), workers=_workers(args))


def _with_seeds(scn, seeds: int):
    import dataclasses

    if seeds < 1:
        raise ValueError(f"--seeds: must be at least 1, got {seeds}")
    return dataclasses.replace(scn, seeds=seeds)


def cmd_run(args) -> int:
    from nnbc.studies.scenario import load

    scn = load(args.scenario)
    out = Path(args.out) if args.out else Path("nnbc-results") / scn.name
    return _run_and_report(scn, out, args.quiet, workers=_workers(args))


def cmd_design_lead(args) -> int:
    from nnbc.model.lead import design_lead, margins
    from nnbc.model.plant import load_model, paper_model
    from nnbc.report.plots import bode_figure

    model = paper_model() if args.model == "paper" else load_model(args.model)
    lead = design_lead(model, args.fc, args.pm)
    m = margins(model, lead)
    print(f"lead C(s) = K (1 + s/wz) / (1 + s/wp), Tustin at Ts = {model.ts:g} s")
    print(f"  K  = {lead.K:.6g}")
    print(f"  wz = {lead.wz:.6g} rad/s  ({lead.fz:.4g} Hz)")
    print(f"  wp = {lead.wp:.6g} rad/s  ({lead.fp:.4g} Hz)")
    print("margins (python-control, plant linearised at x = 0):")
    print(f"  crossover        {m['crossover_hz']:.4g} Hz")
    print(f"  phase margin     {m['phase_margin_deg']:.4g} deg")
    print(f"  gain margin      {m['gain_margin']:.4g} ({m['gain_margin_db']:.3g} dB) "
          f"at {m['phase_crossover_hz']:.4g} Hz")
    print(f"  closed loop      {'stable' if m['closed_loop_stable'] else 'UNSTABLE'}")
    out = Path(args.out)
    bode_figure(model, lead, out / "bode.png")
    print(f"Bode plot: {out / 'bode.png'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="nnbc",
        description="Neural-network null-bias compensation for electro-hydraulic "
                    "flight-control actuators (Bodur, Hancioglu, Efe).")
    p.add_argument("--version", action="version", version=f"nnbc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser("reproduce", help="run the paper's experiments with built-in defaults",
                       description="Run the paper's pulse and sine experiments for every "
                                   "compensator and condition of the built-in scenario; write "
                                   "figures, metrics.csv, metrics.json and report.md.")
    r.add_argument("--out", default="nnbc-results", help="output folder (default: %(default)s)")
    r.add_argument("--quiet", action="store_true", help="no progress line")
    r.add_argument("--workers", type=int, default=None,
                   help="local processes (default: all cores)")
    r.add_argument("--seeds", type=int, default=None,
                   help="seeds per stochastic compensator (default: the scenario's, 20)")
    r.add_argument("--no-long", action="store_true",
                   help="skip the 60 s repeated-pulse divergence check of the NN variants")
    r.set_defaults(func=cmd_reproduce)

    r = sub.add_parser("run", help="run a scenario file",
                       description="Run every condition x experiment x compensator of a "
                                   "scenario TOML file (see scenarios/paper.toml).")
    r.add_argument("scenario", help="scenario TOML file")
    r.add_argument("--workers", type=int, default=None,
                   help="local processes (default: all cores)")
    r.add_argument("--out", default=None,
                   help="output folder (default: nnbc-results/<scenario name>)")
    r.add_argument("--quiet", action="store_true", help="no progress line")
    r.set_defaults(func=cmd_run)

    r = sub.add_parser("design-lead", help="design the lead controller, print margins",
                       description="Design C(s) = K (1 + s/wz)/(1 + s/wp) for a crossover "
                                   "and phase margin on the plant linearised at x = 0; "
                                   "print the design and margins; write a Bode plot.")
    r.add_argument("--fc", type=float, default=5.0, help="crossover [Hz] (default %(default)s)")
    r.add_argument("--pm", type=float, default=60.0,
                   help="phase margin [deg] (default %(default)s)")
    r.add_argument("--model", default="paper", help="'paper' or a model TOML file")
    r.add_argument("--out", default="nnbc-results", help="folder for bode.png")
    r.set_defaults(func=cmd_design_lead)

    for mod in _plugins():
        mod.add_parser(sub)
    return p


def _plugins():
    """Modules contributing subcommands through ``add_parser(subparsers)``."""
    mods = []
    import importlib

    for name in ("identify.core", "studies.sweep", "studies.robustness",
                 "cli.explore"):
        try:
            mods.append(importlib.import_module(f"nnbc.{name}"))
        except ModuleNotFoundError as exc:
            if exc.name != f"nnbc.{name}":
                raise
    return mods


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"nnbc {args.command}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError) as exc:
        msg = " ".join(str(exc).split())
        print(f"nnbc {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
