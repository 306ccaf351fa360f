"""The handler of ``acrobot-mj check``: MuJoCo's mass matrix, bias, accelerations, energy and linearization against the analytic model."""

from __future__ import annotations

from acrobot_mj.arm.check import run_arm_checks
from acrobot_mj.arm.paper_check import run_checks, BOUNDS, FD_STEP, NOT_CHECKABLE
from acrobot_mj.cli._common import arm_from_args, params_from, print_json
from acrobot_mj.cli._format import number


def run(args) -> int:
    if args.arm and not args.param:  # any arm: MuJoCo against the n-link model
        rep = run_arm_checks(arm_from_args(args), samples=args.samples, seed=args.seed).as_dict()
    else:  # the paper's arm (or --param variants of it): MuJoCo against the paper's closed form (1)-(8)
        rep = run_checks(params_from(args), samples=args.samples, seed=args.seed).as_dict()
    if args.json:
        print_json(rep)
        return 0 if rep["passed"] else 1
    rows = [("mass matrix", "mj_fullM vs the model's N(q)", "max_mass_matrix_error"),
            ("bias force", "qfrc_bias vs the model's Coriolis and gravity", "max_bias_error"),
            ("accelerations", "qacc vs the model's forward dynamics", "max_qacc_error"),
            ("energy", "data.energy vs the model's", "max_energy_error"),
            ("linearization", "mjd_transitionFD vs (A, B), at the upright", "max_linearization_error"),
            ("linearization", "mjd_transitionFD vs (A, B), random states", "max_linearization_error_random_states"),
            ("energy drift", f"tau = 0, {rep['energy_duration_s']:g} s of RK4 at 1 ms", "energy_drift")]
    bounds, unchecked = rep["bounds"], set(rep["not_checkable"])
    within = {key for *_, key in rows if key not in unchecked and rep[key] is not None and rep[key] <= bounds[key]}
    print(f"MuJoCo {rep['mujoco_version']}: {rep['samples']} random states and torques (seed {rep['seed']});"
          f" {len(within)} of {len(rows) - len(unchecked)} checks within their bounds"
          + (f", {len(unchecked)} not checkable" if unchecked else "") + ".")
    print(f"Condition number of the mass matrix: up to {number(rep['mass_matrix_condition'], 2)} over these states."
          " Largest relative errors (dimensionless):")
    wide = [max(len(r[i]) for r in rows) for i in (0, 1)]
    for what, how, key in rows:
        scaled = bounds[key] != BOUNDS[key]
        verdict = "not checkable" if key in unchecked else "ok" if key in within else "FAIL"
        bound = f"{bounds[key]:.2g}" + ("*" if scaled else "")
        print(f"  {what:<{wide[0]}s}  {how:<{wide[1]}s}  {number(rep[key], 2):>8s}  bound {bound:<9s} {verdict}")
    if any(bounds[k] != BOUNDS[k] for k in BOUNDS):
        print("  * bound raised to what round-off alone reaches on this arm (accelerations: 100 x machine epsilon x\n"
              f"    the condition number; linearizations: MuJoCo's finite differences, step {FD_STEP:g}, at the states'\n"
              "    velocities and accelerations): an error within it is the arm's conditioning, not a wrong model")
    if unchecked:
        print(f"  not checkable: round-off alone can reach {NOT_CHECKABLE:.0%} or more of these quantities on this"
              " arm,\n    so no digit of them is compared")
    if {key for *_, key in rows} - unchecked - within == {"energy_drift"}:
        print("  with the accelerations within their bound, an energy drift above its bound is RK4's error at 1 ms\n"
              "    on this arm's fastest motions")
    if rep["mujoco_warnings"]:
        print(f"  MuJoCo warned {rep['mujoco_warning_count']} time{'s' * (rep['mujoco_warning_count'] > 1)}; the"
              " first of each kind: FAIL")
        for message in rep["mujoco_warnings"]:
            print(f"    {' '.join(message.split())}")
    return 0 if rep["passed"] else 1
