"""``acrobot-mj gains``: the stabilizer gain K of (19)-(25) by pole placement."""

from __future__ import annotations

from acrobot_mj.cli._common import complex_arg, add_param_args, params_from, print_json
from acrobot_mj.arm.params import PAPER_PRINTED
from acrobot_mj.cli._format import number
from acrobot_mj.controllers.paper import closed_loop_eigenvalues, stabilizer_gain

def _complex_text(z: complex) -> str:
    """An eigenvalue to 6 significant digits: ``-3``, ``-1+2j``; an imaginary part below 1e-9 is dropped."""
    if abs(z.imag) < 1e-9:
        return number(z.real, 6)
    return f"{number(z.real, 6)}{'+' if z.imag >= 0 else '-'}{number(abs(z.imag), 6)}j"


def _cmd_gains(args) -> int:
    params = params_from(args, rigid=True)  # K is designed on the rigid-body model (no damping, friction, limit)
    if args.printed_params:
        params = PAPER_PRINTED.replace(**dict(args.param))
    K = stabilizer_gain(params, args.poles)
    ev = closed_loop_eigenvalues(params, K)
    out = {
        "K": [float(x) for x in K],
        "poles": [float(p.real) if p.imag == 0 else str(p) for p in args.poles],
        "closed_loop_eigenvalues": [float(e.real) if abs(e.imag) < 1e-9 else str(complex(e)) for e in ev],
        "params": params.as_dict(),
    }
    if args.json:
        print_json(out)
    else:
        print("K =", "[" + ", ".join(f"{x:.4f}" for x in K) + "] N m/rad, N m/rad, N m s/rad, N m s/rad (tau = -K (z - z*))")
        print("eig(A - B K) =", "[" + ", ".join(_complex_text(complex(e)) for e in ev) + "] 1/s")
    return 0


def register(sub) -> None:
    p = sub.add_parser("gains", help="the stabilizer gain K of (19)-(25) by pole placement",
                       description="K from python-control's place such that eig(A - B K) = poles (default the paper's"
                       " -3 -4 -5 -6); tau = -K (z - z*).")
    p.add_argument("--poles", type=complex_arg, nargs=4, default=[-3.0, -4.0, -5.0, -6.0], metavar="P",
                   help="4 distinct poles with negative real part, complex ones in conjugate pairs")
    p.add_argument("--printed-params", action="store_true", help="use the paper's parameters (21) exactly as printed (J1 = 0.083)")
    add_param_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object with K, poles, closed_loop_eigenvalues")
    p.set_defaults(func=_cmd_gains)
