"""``nnbc design-lead``: design the lead (or lag) controller, print it and its margins."""

from __future__ import annotations

import sys
from pathlib import Path

#: A design "meets" the specification when the crossover is within this relative
#: tolerance of ``--fc`` and the phase margin within ``PM_TOL`` degrees of ``--pm``.
FC_TOL = 0.02
PM_TOL = 1.0


def check_design(m: dict, fc: float, pm: float) -> list[str]:
    """What a design misses: ``[]`` if the linearised closed loop is stable and the
    crossover and phase margin are those asked for."""
    bad = []
    if not m["closed_loop_stable"]:
        bad.append(f"the linearised closed loop is UNSTABLE (largest pole radius "
                   f"{m['max_pole_radius']:.6g})")
    fcx = m["crossover_hz"]
    if not (fcx == fcx and abs(fcx - fc) <= FC_TOL * fc):
        bad.append(f"crossover {fcx:.4g} Hz instead of {fc:g} Hz")
    pmx = m["phase_margin_deg"]
    if not (pmx == pmx and abs(pmx - pm) <= PM_TOL):
        bad.append(f"phase margin {pmx:.4g} deg instead of {pm:g} deg")
    return bad


#: Bytes of a model file's parsed TOML per byte of the file (Python objects; measured
#: about 12 for a file of coefficients) and of the design per model order: the
#: frequency grid of the Bode plot and margins (FREQ_POINTS complex values per
#: coefficient) and python-control's n x n closed-loop matrices and eigenvalues.
TOML_BYTES_PER_BYTE = 30
FREQ_POINTS = 2000
BODE_BYTES = 10_000_000


def estimate(model_file: str | None, order: int | None = None) -> dict:
    """The design's peak memory [bytes]: the model file parsed (from its size, before it
    is read) or the design at model ``order``."""
    import os

    from nnbc.scenario import budget

    nbytes = budget.BASE_BYTES + BODE_BYTES
    if model_file is not None:
        try:
            nbytes += os.path.getsize(model_file) * TOML_BYTES_PER_BYTE
        except OSError:
            pass  # load_model names the file
    if order is not None:
        nbytes += 16.0 * FREQ_POINTS * order + 8.0 * 10 * order * order
    return {"bytes": nbytes, "seconds": 0.0, "runs": 1}


def cmd_design_lead(args) -> int:
    """``nnbc design-lead``: design the lead, print margins, write the Bode plot; exit 1
    when the design misses its targets."""
    from nnbc.cli.common import apply_run_options, command_line
    from nnbc.errors import InputError
    from nnbc.fileio import atomic_path, check_out_file, png_metadata
    from nnbc.scenario import budget

    apply_run_options(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a folder", source="--out")
    from nnbc.fileio import real_target

    path = check_out_file(real_target(out) / "bode.png", force=args.force, need=2e6,
                          command=command_line())
    src = "paper" if args.model == "paper" else args.model
    budget.check(estimate(None if src == "paper" else src),
                 source=None if src == "paper" else src, key=None,
                 hint="raise --max-memory" if src == "paper"
                 else "the model file is too large to read")
    from nnbc.model.lead import design_lead, margins
    from nnbc.model.plant import load_model, paper_model

    model = paper_model() if args.model == "paper" else load_model(args.model)
    order = max(len(model.num), len(model.den))
    budget.check(estimate(None, order), source=None if src == "paper" else src,
                 key=None if src == "paper" else "model.den",
                 hint=f"a model of order {order - 1} is beyond what the design can hold; "
                      "identify a lower-order model")
    try:
        lead = design_lead(model, args.fc, args.pm)
    except InputError as exc:  # name the flags the user typed, not the scenario keys
        flag = "--pm" if exc.key == "controller.pm" else "--fc"
        raise InputError(exc.reason, source=flag) from None
    m = margins(model, lead)
    from nnbc.report.plots import bode_figure

    # the plot is written before anything is printed: an unwritable --out is one error
    # line, not a design followed by an error
    fig = bode_figure(model, lead, spec=(args.fc, args.pm))
    with atomic_path(path, flag="--out") as tmp:
        fig.savefig(tmp, dpi=110, format="png", metadata=png_metadata())  # nnbc's mark
    kind = "lead" if lead.wz < lead.wp else "lag"
    print(f"{kind} C(s) = K (1 + s/wz) / (1 + s/wp), Tustin at Ts = {model.ts:g} s")
    if kind == "lag":
        print(f"  (a lag network: zero {lead.fz:.4g} Hz above pole {lead.fp:.4g} Hz; the "
              f"plant already has more than {args.pm:g} deg of phase margin at {args.fc:g} Hz)")
    print(f"  K  = {lead.K:.6g}")
    print(f"  wz = {lead.wz:.6g} rad/s  ({lead.fz:.4g} Hz)")
    print(f"  wp = {lead.wp:.6g} rad/s  ({lead.fp:.4g} Hz)")
    print("margins (python-control, plant linearised at x = 0):")
    print(f"  crossover        {m['crossover_hz']:.4g} Hz")
    print(f"  phase margin     {m['phase_margin_deg']:.4g} deg")
    print(f"  gain margin      {m['gain_margin']:.4g} ({m['gain_margin_db']:.3g} dB) "
          f"at {m['phase_crossover_hz']:.4g} Hz")
    print(f"  closed loop      {'stable' if m['closed_loop_stable'] else 'UNSTABLE'}")
    print(f"Bode plot written to {out / 'bode.png'} (--out {out})")
    bad = check_design(m, args.fc, args.pm)
    if bad:
        print(f"nnbc design-lead: the design misses the specification: {'; '.join(bad)}",
              file=sys.stderr)
        return 1
    return 0


def add_parser(sub) -> None:
    """Register ``nnbc design-lead`` and its options."""
    r = sub.add_parser("design-lead", help="design the lead controller, print margins",
                       description="Design C(s) = K (1 + s/wz)/(1 + s/wp) for a crossover "
                                   "and phase margin on the plant linearised at x = 0; "
                                   "print the design and margins; write a Bode plot. Exit "
                                   "status 1 when the design misses the crossover or the "
                                   "phase margin, or the closed loop is unstable.")
    r.add_argument("--fc", type=float, default=5.0,
                   help="crossover [Hz], below the Nyquist frequency (default %(default)s)")
    r.add_argument("--pm", type=float, default=60.0,
                   help="phase margin [deg] (default %(default)s)")
    r.add_argument("--model", default="paper", help="'paper' or a model TOML file")
    r.add_argument("--out", default="nnbc-results",
                   help="folder for bode.png (default: %(default)s)")
    from nnbc.cli.common import add_force_option, add_memory_option

    add_force_option(r, "an existing bode.png")
    add_memory_option(r)
    r.set_defaults(func=cmd_design_lead)
