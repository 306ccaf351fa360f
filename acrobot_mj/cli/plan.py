"""``acrobot-mj plan``: a swing-up of any arm planned by trajectory optimization (CasADi and IPOPT), as a plan file."""

from __future__ import annotations

import argparse

from acrobot_mj.cli._common import add_arm_arg, float_arg, int_in


def _turns(text: str) -> tuple:
    """--end K1,K2,...: one whole number of turns per joint."""
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be whole numbers of turns separated by commas, got {text!r}") from None


def register(sub) -> None:
    p = sub.add_parser("plan", help="plan a swing-up of any arm by trajectory optimization; write it as a plan file",
                       description="Direct collocation (Hermite-Simpson) of a swing-up from hanging at rest to the"
                       " upright at rest, solved by IPOPT (CasADi), on the package's analytic model; the solution"
                       " is checked against scipy's solve_ivp of its own torques before the plan file is written."
                       " Run the plan with `acrobot-mj simulate --arm ARM --controller plan:FILE.json` (TVLQR"
                       " tracking, then LQR at the top). An arm that cannot reach the upright under its torque"
                       " limits, a solver failure or the time limit end with one line on stderr, exit status 2,"
                       " and no file.")
    add_arm_arg(p)
    p.add_argument("--out", metavar="FILE.json", required=True, help="the plan file to write (atomically)")
    p.add_argument("--cost", default=None, metavar="time|effort|mix",
                   help="time: J = T; effort: J = integral of sum (tau_j / limit_j)^2 dt; mix: their sum (default)")
    p.add_argument("--torque-limit", type=float_arg, default=None, metavar="N_M",
                   help="the torque bound [N m] of every motor without its own limit in the arm's description"
                   " (default 100)")
    p.add_argument("--nodes", type=int_in(4, 2000), default=None, metavar="N",
                   help="collocation intervals of the first solve (default 100); a solution that its check finds"
                   " inaccurate is solved again on twice the intervals, up to 400")
    p.add_argument("--duration", type=float_arg, default=None, metavar="SECONDS",
                   help="a fixed duration T [s] of the swing-up (default: free, within --max-duration)")
    p.add_argument("--max-duration", type=float_arg, default=None, metavar="SECONDS",
                   help="the longest free duration [s] (default 10)")
    p.add_argument("--end", type=_turns, default=None, metavar="K1,K2,...",
                   help="the end angles 2 pi K_i [rad], one whole number of turns per joint (default all 0:"
                   " link 1 swings from pi to 0)")
    p.add_argument("--time-limit", type=float_arg, default=None, metavar="SECONDS",
                   help="the solver's wall-clock budget over all its tries [s] (default 120)")
    p.add_argument("--json", action="store_true", help="print the plan's summary as one JSON object")
    p.set_defaults(handler="plan")  # acrobot_mj.cli.run.plan runs it
