"""The handler of ``acrobot-mj gains``: the stabilizer gain K of (19)-(25) by pole placement."""

from __future__ import annotations

from acrobot_mj.cli._common import params_from, print_json
from acrobot_mj.arm.params import PAPER_PRINTED
from acrobot_mj.cli._format import number
from acrobot_mj.controllers.paper import closed_loop_eigenvalues, stabilizer_gain


def _complex_text(z: complex) -> str:
    """An eigenvalue to 6 significant digits: ``-3``, ``-1+2j``; an imaginary part below 1e-9 is dropped."""
    if abs(z.imag) < 1e-9:
        return number(z.real, 6)
    return f"{number(z.real, 6)}{'+' if z.imag >= 0 else '-'}{number(abs(z.imag), 6)}j"


def run(args) -> int:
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
