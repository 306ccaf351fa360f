"""``acrobot-mj gains``: the stabilizer gain K of (19)-(25) by pole placement."""

from __future__ import annotations

from acrobot_mj.cli._common import complex_arg, add_param_args


def register(sub) -> None:
    p = sub.add_parser("gains", help="the stabilizer gain K of (19)-(25) by pole placement",
                       description="K from python-control's place such that eig(A - B K) = poles (default the paper's"
                       " -3 -4 -5 -6); tau = -K (z - z*).")
    p.add_argument("--poles", type=complex_arg, nargs=4, default=[-3.0, -4.0, -5.0, -6.0], metavar="P",
                   help="4 distinct poles with negative real part, complex ones in conjugate pairs")
    p.add_argument("--printed-params", action="store_true", help="use the paper's parameters (21) exactly as printed (J1 = 0.083)")
    add_param_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object with K, poles, closed_loop_eigenvalues")
    p.set_defaults(handler="gains")  # acrobot_mj.cli.run.gains runs it
