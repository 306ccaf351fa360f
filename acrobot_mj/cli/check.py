"""``acrobot-mj check``: MuJoCo's mass matrix, bias, accelerations, energy and linearization against the analytic model."""

from __future__ import annotations

from acrobot_mj.cli._common import SEED_MAX, _int_in, add_param_args, arm_from_args, params_from, print_json


def _cmd_check(args) -> int:
    if args.arm and not args.param:  # any arm: MuJoCo against the n-link model
        from acrobot_mj.arm.check import run_arm_checks

        rep = run_arm_checks(arm_from_args(args), samples=args.samples, seed=args.seed).as_dict()
    else:  # the paper's arm (or --param variants of it): MuJoCo against the paper's closed form (1)-(8)
        from acrobot_mj.arm.paper_check import run_checks

        rep = run_checks(params_from(args), samples=args.samples, seed=args.seed).as_dict()
    from acrobot_mj.arm.paper_check import BOUNDS

    labels = {
        "max_mass_matrix_error": "mass matrix  mj_fullM vs N(q) (3)",
        "max_bias_error": "bias force   qfrc_bias vs M + P (4)-(5)",
        "max_qacc_error": "accelerations qacc vs g + h tau (6)-(8)",
        "max_energy_error": "energy       data.energy vs analytic",
        "max_linearization_error": "linearization mjd_transitionFD vs (A, B) at the upright",
        "max_linearization_error_random_states": "linearization at random states",
        "energy_drift": f"energy drift, tau = 0, {rep['energy_duration_s']:g} s of RK4 at 1 ms",
    }
    rows = [(labels[key], key, bound) for key, bound in BOUNDS.items()]
    passed = all(rep[key] <= bound for _, key, bound in rows) and not rep["mujoco_warnings"]
    if args.json:
        print_json(rep)
        return 0 if passed else 1
    from acrobot_mj.cli._format import number

    ok = sum(rep[key] <= bound for _, key, bound in rows)
    print(f"MuJoCo {rep['mujoco_version']}: {rep['samples']} random states and torques (seed {rep['seed']});"
          f" {ok} of {len(rows)} checks within their bounds. Largest relative errors (dimensionless):")
    for label, key, bound in rows:
        verdict = "ok" if rep[key] <= bound else "FAIL"
        print(f"  {label:<58s} {number(rep[key], 2):>8s}  (bound {bound:g}) {verdict}")
    for message in rep["mujoco_warnings"]:
        print(f"  MuJoCo warned: {' '.join(message.split())} FAIL")
    return 0 if passed else 1


def register(sub) -> None:
    from acrobot_mj.arm.paper_check import MAX_SAMPLES

    p = sub.add_parser("check", help="cross-check MuJoCo against the analytic model (1)-(8), or any arm's",
                       description="Cross-check MuJoCo's mass matrix, bias forces, accelerations, linearization and"
                       " energy against the analytic model at fresh random states; prints the largest errors. The"
                       " paper's arm (and --param variants) against the paper's closed form (1)-(8); any --arm"
                       " against the n-link model. Exit status 1 if a bound is exceeded or MuJoCo warned.")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--samples", type=_int_in(1, MAX_SAMPLES), default=1000,
                   help=f"random states and torques, at most {MAX_SAMPLES} (default 1000)")
    p.add_argument("--seed", type=_int_in(0, SEED_MAX), default=None, help="random seed (default: fresh)")
    add_param_args(p)
    p.set_defaults(func=_cmd_check)
