"""``nnbc identify``: the parser (the command itself, its checks and messages are
:func:`nnbc.identify.core.run_cli`, owned by the identification module)."""

from __future__ import annotations


def cmd_identify(args) -> int:
    from nnbc.identify.core import run_cli

    return run_cli(args)


def add_parser(subparsers):
    p = subparsers.add_parser(
        "identify", help="identify a Hammerstein-Wiener actuator model from test data",
        description="Fit input nonlinearity -> OE(nb, nf, nk) -> output nonlinearity by "
                    "minimising the simulation error; write a model file nnbc run loads.")
    p.add_argument("data", help="data file: .csv (with header), .mat or .npz")
    p.add_argument("--input", required=True, metavar="COL", help="input column/variable")
    p.add_argument("--output", required=True, metavar="COL", help="output column/variable")
    p.add_argument("--ts", required=True, type=float, metavar="SECONDS", help="sample time")
    p.add_argument("--split", type=float, default=0.5, metavar="FRACTION",
                   help="fraction of samples (from the start) for estimation (default 0.5)")
    p.add_argument("--input-nl", default="deadzone",
                   help="none, deadzone, saturation, pwlN, polyN (default deadzone)")
    p.add_argument("--orders", type=int, nargs=3, default=(2, 3, 3),
                   metavar=("NB", "NF", "NK"), help="linear block orders (default 2 3 3)")
    p.add_argument("--output-nl", default="poly2",
                   help="none, polyN, pwlN (default poly2)")
    p.add_argument("--integrator", action="store_true",
                   help="constrain the linear block to contain a pole at z = 1")
    p.add_argument("--starts", type=int, default=4, help="number of starts (default 4)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", default="identify-out", metavar="DIR",
                   help="output directory (default identify-out)")
    p.set_defaults(func=cmd_identify)
    return p
