"""``nnbc reproduce`` and ``nnbc run SCENARIO.toml``."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from nnbc.cli.common import (
    add_run_options,
    apply_run_options,
    command_line,
    say,
    warn,
    workers,
)

LONG_DURATION = 60.0


def _with_seeds(scn, seeds):
    import dataclasses

    from nnbc.errors import InputError

    if seeds is None:
        return scn
    if seeds < 1:
        raise InputError(f"must be at least 1, got {seeds}", source="--seeds")
    return dataclasses.replace(scn, seeds=seeds)


def guard(scn, args, long: bool, n_workers: int) -> dict:
    """Estimate the job; refuse it beyond ``--max-memory`` (naming the key); print the
    estimate of a long job."""
    from nnbc.scenario import budget

    n_long = 0
    if long:
        n_long = _long_runs(scn)
    est = budget.scenario_estimate(scn, workers=n_workers, long_runs=n_long,
                                   long_samples=round(LONG_DURATION / scn.plant.ts))
    one = budget.scenario_estimate(_with_seeds(scn, 1), workers=n_workers)
    by_seeds = scn.seeds > 1 and one["bytes"] <= budget.limit()
    src = "--seeds" if getattr(args, "seeds", None) is not None else scn.source
    if by_seeds:
        key = None if src == "--seeds" else "simulation.seeds"
        hint = "use fewer seeds (--seeds N)"
    else:
        longest = max(scn.experiments.values(), key=lambda e: e.duration)
        key = f"experiments.{longest.name}.duration"
        src = scn.source
        hint = ("shorten the experiments, raise simulation.decimate (logs every N-th "
                "sample) or use fewer --workers")
    budget.check(est, source=src, key=key, hint=hint)
    if getattr(args, "verbose", False):
        budget.announce(est, "estimate", threshold=0.0)
    elif not getattr(args, "quiet", False):
        budget.announce(est, "estimate")
    est["long_runs"] = n_long
    return est


def _long_runs(scn) -> int:
    from nnbc.compensators.nn import NNPaper

    if not any(isinstance(c, NNPaper) for c in scn.compensators.values()):
        return 0
    from nnbc.studies.divergence import long_plan

    plan, _, _ = long_plan(scn, seeds=1, duration=LONG_DURATION)  # no seed lists yet
    return len(plan) * scn.seeds


def _diagnosis_job(scn, out: Path) -> list[str]:
    """The sign diagnosis, run and drawn in one worker."""
    from nnbc.report.nn import diagnosis_section
    from nnbc.studies.divergence import sign_diagnosis

    return diagnosis_section(sign_diagnosis(scn), out)


def nn_report(results, scn, out: Path, long: bool, pool) -> list[str]:
    """The NN sections of report.md: the comparison's figures, the sign diagnosis and
    (``long``) the divergence check, all on ``pool`` at once (the workers draw figures
    while they run the long check)."""
    from nnbc.parallel import run_jobs
    from nnbc.report import nn
    from nnbc.studies import divergence

    if not divergence.has_paper_nn(scn):
        return []
    jobs: list = []
    md = nn.nn_sections(results, scn, out, jobs)
    i_diag = len(jobs)
    jobs.append((_diagnosis_job, (scn, out), {}))
    plan, seeds, long_jobs = (divergence.long_plan(scn, duration=LONG_DURATION) if long
                              else ([], 0, []))
    t0 = time.perf_counter()
    done = run_jobs(long_jobs + jobs, pool)
    md += done[len(long_jobs) + i_diag]
    if long:
        lines, recs = nn.long_summary(plan, seeds, LONG_DURATION, done[:len(long_jobs)],
                                      time.perf_counter() - t0)
        md += lines
        nn.write_long_check(recs, out)
    return ["\n".join(md)]


#: Output size estimate [bytes] of ``nnbc run``: the report, tables and manifest, each
#: experiment's figure per condition, the NN sections' figures, one metrics row per run
#: (measured: the paper's scenario writes about 3 MB).
OUT_BASE_BYTES = 2e6
OUT_FIGURE_BYTES = 2e5
OUT_ROW_BYTES = 2e3


def output_bytes(scn, est: dict) -> float:
    """The free disk space ``nnbc run`` checks for before it starts (docs/outputs.md)."""
    figs = len(scn.experiments) * (len(scn.conditions) + 2) + 10
    return OUT_BASE_BYTES + figs * OUT_FIGURE_BYTES + est["runs"] * OUT_ROW_BYTES


def run_and_report(scn, out: Path, args, long: bool = True) -> int:
    """Run scenario ``scn`` and write its report into ``out`` (one transaction: the folder
    is swapped in when complete); returns the exit status."""
    from nnbc.fileio import OutputTransaction, check_out_dir
    from nnbc.parallel import Pool
    from nnbc.progress import Progress

    n_workers = workers(args)
    est = guard(scn, args, long, n_workers)
    quiet = getattr(args, "quiet", False)
    t0 = time.perf_counter()
    # --out checked (and locked: one writer per folder) before any work
    out = check_out_dir(out, need=output_bytes(scn, est), command=command_line())
    with OutputTransaction(out, command_line()) as tx:
        # after every check that can refuse the run: a refused run prints its one error
        warn(args, scn)
        from nnbc.report.tables import text_table, write_outputs
        from nnbc.studies.experiments import init_worker, run_scenario

        with Pool(n_workers, init_worker, (scn,)) as pool:
            n_runs = est["runs"] - est["long_runs"]
            prog = Progress(1.0, "run", enabled=not quiet, runs=n_runs)
            prog.total = sum(round(e.duration / scn.plant.ts) * len(scn.conditions)
                             * len(scn.seeds_for(c)) for e in scn.experiments.values()
                             for c in scn.compensators.values())
            results = run_scenario(scn, progress=prog, traces="seed0", pool=pool)
            prog.done()
            t1 = time.perf_counter()
            say(args, f"{len(results)} runs in {t1 - t0:.1f} s")
            n_long = est["long_runs"] if long else 0
            if not quiet:
                what = (f"divergence check ({n_long} runs of {LONG_DURATION:g} s) and "
                        if n_long else "")
                print(f"  {what}figures ...", file=sys.stderr, flush=True)
            extra = nn_report(results, scn, tx.path, long, pool)
            rows = write_outputs(results, tx.path, scn, extra_sections=extra, pool=pool)
            say(args, f"figures and tables in {time.perf_counter() - t1:.1f} s")
    print(text_table(rows, units=scn.units))
    n_div = sum(r.diverged for r in results)
    long_txt = f" + {n_long} divergence-check runs of {LONG_DURATION:g} s" if n_long else ""
    shown = Path(args.out) if getattr(args, "out", None) else out  # as typed (a symlink)
    print(f"\n{len(results)} runs{long_txt} in {time.perf_counter() - t0:.1f} s"
          f"{f', {n_div} diverged' if n_div else ''}; results in {shown}/ "
          "(report.md, metrics.csv, metrics.json, figures, manifest.json)")
    return 0


def cmd_reproduce(args) -> int:
    """``nnbc reproduce``: the built-in paper scenario."""
    from nnbc.scenario.spec import default

    apply_run_options(args)
    scn = _with_seeds(default(), args.seeds)
    return run_and_report(scn, Path(args.out), args, long=not args.no_long)


def cmd_run(args) -> int:
    """``nnbc run SCENARIO``: a scenario file."""
    from nnbc.scenario.spec import load, safe_name

    apply_run_options(args)
    scn = _with_seeds(load(args.scenario), args.seeds)
    out = (Path(args.out) if args.out is not None
           else Path("nnbc-results") / safe_name(scn.name))
    return run_and_report(scn, out, args, long=not args.no_long)


def _common(r) -> None:
    add_run_options(r)
    r.add_argument("--seeds", type=int, default=None,
                   help="seeds per stochastic compensator (default: the scenario's)")
    r.add_argument("--no-long", action="store_true",
                   help="skip the 60 s repeated-pulse divergence check of the NN variants")


def add_parser(sub) -> None:
    """Register ``nnbc reproduce`` and ``nnbc run`` and their options."""
    r = sub.add_parser("reproduce", help="run the paper's experiments with built-in defaults",
                       description="Run the paper's pulse and sine experiments for every "
                                   "compensator and condition of the built-in scenario; write "
                                   "figures, metrics.csv, metrics.json and report.md (built "
                                   "in a temporary folder, swapped in when complete).")
    r.add_argument("--out", default="nnbc-results", help="output folder (default: %(default)s)")
    _common(r)
    r.set_defaults(func=cmd_reproduce)

    r = sub.add_parser("run", help="run a scenario file",
                       description="Run every condition x experiment x compensator of a "
                                   "scenario TOML file (see scenarios/paper.toml).")
    r.add_argument("scenario", help="scenario TOML file")
    r.add_argument("--out", default=None,
                   help="output folder (default: nnbc-results/<scenario name>)")
    _common(r)
    r.set_defaults(func=cmd_run)
