"""``nnbc export-fmu {plant|controller|loop} [SOURCE] --out FILE.fmu``.

``SOURCE`` is ``paper`` (default: the paper's model and scenario), a model file (TOML
with a ``[model]`` table, as written by ``nnbc identify``) or a scenario file (its plant,
lead and compensator).  Bad input prints one line naming the file and key and exits 2;
nothing is written unless the FMU is built.
"""

from __future__ import annotations

import re
from pathlib import Path

from nnbc.errors import InputError

KINDS = ("plant", "controller", "loop")


def _is_model_file(path: Path) -> bool:
    from nnbc.fileio import read_toml

    doc = read_toml(path, "model or scenario file", InputError, allow_empty=False)
    return "model" in doc


def resolve_source(source: str, kind: str = "plant"):
    """``(model, scenario)`` for ``source``: ``paper``, a model file or a scenario file.
    For a model file, ``scenario`` is ``None`` for the plant, and the built-in scenario
    with that plant (lead designed on it) for the controller and the loop."""
    from nnbc.model.plant import load_model
    from nnbc.scenario.spec import build, default, load

    if source == "paper":
        scn = default()
        return scn.plant, scn
    path = Path(source)
    if not path.is_file():
        raise InputError("no such file", source=source)
    if _is_model_file(path):
        model = load_model(path)
        if kind == "plant":
            return model, None
        scn = build({"plant": {"model": str(path.resolve())}}, source=str(path))
        return scn.plant, scn
    scn = load(path)
    return scn.plant, scn


def _check_out(out: str, kind: str, force: bool = False) -> Path:
    """``--out``: a ``.fmu`` name; an existing file only if nnbc wrote it (its
    ``generationTool``) or with ``--force``; locked, writable, with room (checked before
    the build, :func:`nnbc.fileio.check_out_file`).  Returns the path written (a
    symlink's target)."""
    from nnbc.cli.common import command_line
    from nnbc.fileio import check_out_file

    p = Path(out)
    if p.suffix != ".fmu":
        raise InputError(f"must end in .fmu, got {out!r}", source="--out")
    if p.is_dir():
        raise InputError(f"{out} is a folder", source="--out")
    return check_out_file(p, force=force, need=FMU_BYTES, command=command_line())


#: Free space [bytes] an FMU needs (sources and one binary: about 0.2 MB; with margin).
FMU_BYTES = 5e6


def _check_identifier(ident: str) -> str:
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,63}", ident):
        raise InputError(f"not a C identifier: {ident!r}", source="--identifier")
    return ident


def cmd_export_fmu(args) -> int:
    """``nnbc export-fmu``: write a plant, controller or loop FMU."""
    from nnbc.cli.common import apply_run_options
    from nnbc.export.fmu import export_fmu

    apply_run_options(args)
    out = _check_out(args.out if args.out is not None else f"nnbc_{args.kind}.fmu", args.kind,
                     force=args.force)
    ident = _check_identifier(args.identifier or f"nnbc_{args.kind}")
    if not (args.stop_time > 0):
        raise InputError(f"must be positive, got {args.stop_time}", source="--stop-time")
    if args.seed < 0:
        raise InputError(f"must be >= 0, got {args.seed}", source="--seed")
    if args.kind == "plant" and args.compensator:
        raise InputError("only for the controller and the loop", source="--compensator")
    model, scn = resolve_source(args.source, args.kind)
    from nnbc.fileio import atomic_path

    # the temporary beside --out is made first: an unwritable --out fails before the build
    with atomic_path(out, flag="--out") as tmp:
        info = export_fmu(args.kind, model, tmp, scenario=scn, compensator=args.compensator,
                          identifier=ident, binary=not args.no_binary, cc=args.cc,
                          stop_time=args.stop_time, units=(args.u_unit, args.y_unit),
                          seed=args.seed, fmi_version=args.fmi_version)
    lib = info["binary"] or "none (source FMU only)"
    comp = (f", compensator {info['compensator']} (seed {info['seed']})"
            if "compensator" in info else "")
    print(f"{out}: FMI {args.fmi_version} co-simulation FMU '{ident}' ({args.kind}, model "
          f"'{model.name}', Ts = {model.ts:g} s{comp}), guid {info['guid']}")
    print(f"  variables: {', '.join(info['variables'])}")
    print(f"  binary: {lib}; sources: {len([f for f in info['files'] if f.startswith('sources/')])}"
          f" files (cflags {info['cflags']})")
    return 0


def add_parser(sub) -> None:
    """Register ``export-fmu`` on the sub-parsers ``sub``."""
    r = sub.add_parser(
        "export-fmu", help="export the plant, the controller or the loop as an FMI 2.0/3.0 FMU",
        description="Write an FMI 2.0 (or 3.0) co-simulation FMU (C sources and a binary for this "
                    "platform): 'plant' (input u, output y, tunable dead-zone edges a, b), "
                    "'controller' (inputs ref, y; output u) or 'loop' (input ref; outputs "
                    "y, u), sampled at the model's Ts. See docs/fmu.md.")
    r.add_argument("kind", choices=KINDS, help="what to export")
    r.add_argument("source", nargs="?", default="paper",
                   help="'paper' (default), a model TOML file or a scenario TOML file")
    r.add_argument("--out", default=None, help="the .fmu file (default nnbc_KIND.fmu)")
    r.add_argument("--compensator", default=None,
                   help="controller/loop: the scenario's compensator (default constant-bias)")
    r.add_argument("--seed", type=int, default=0,
                   help="controller/loop: seed of a stochastic compensator's initial weights "
                        "(as nnbc run's seeds; default 0)")
    r.add_argument("--identifier", default=None,
                   help="modelIdentifier, the library name (default nnbc_KIND)")
    r.add_argument("--stop-time", type=float, default=8.0,
                   help="default experiment stop time [s] (default %(default)s)")
    r.add_argument("--u-unit", default=None, help="unit of the command u (the paper gives none)")
    r.add_argument("--y-unit", default=None, help="unit of the position y (the paper gives none)")
    r.add_argument("--fmi-version", choices=("2.0", "3.0"), default="2.0",
                   help="FMI version (default %(default)s)")
    r.add_argument("--no-binary", action="store_true", help="source FMU only (no compiler)")
    r.add_argument("--cc", default=None, help="C compiler (default $CC or cc)")
    from nnbc.cli.common import add_force_option, add_memory_option

    add_force_option(r, "an existing --out file")
    add_memory_option(r)
    r.set_defaults(func=cmd_export_fmu)
