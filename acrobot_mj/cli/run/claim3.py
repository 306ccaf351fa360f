"""The handler of ``acrobot-mj claim3``: the paper's claim (3), measured on arms with more links and passive joints."""

from __future__ import annotations

from pathlib import Path

from acrobot_mj.cli._common import print_json
from acrobot_mj.cli._format import show_progress
from acrobot_mj.studies import claim3


def outputs(args) -> list:
    out = Path(args.out_dir)
    return [out / "claim3.json", out / "claim3.md"] + ([] if args.no_video else [out / f"{a}.mp4" for a in args.arms])


def run(args) -> int:
    report = claim3.run(arms=tuple(args.arms), samples=args.samples, budget=args.budget, max_torque=args.max_torque,
                        perturbed=args.perturbed, variants=args.variants, seed=args.seed,
                        progress=show_progress(args))
    paths = claim3.write(report, args.out_dir, video=not args.no_video)
    if args.json:
        print_json(report)
    else:
        works = [a["arm"] for a in report["arms"] if a["fastest"]
                 and a["fastest"]["max_torque"] == a["search"]["max_torque"]]
        print(f"{len(works)} of {len(report['arms'])} arms swing up and balance within {args.max_torque:g} N m per"
              " motor with a plan the search found and MuJoCo verified" + (f": {', '.join(works)}" if works else "")
              + "\n")
        planned = [a["arm"] for a in report["arms"] if a["planner"].get("balanced")]
        print(f"{len(planned)} of {len(report['arms'])} arms swing up and balance in MuJoCo with the planner's plan"
              f" (within {args.max_torque:g} N m per motor) tracked by TVLQR"
              + (f": {', '.join(planned)}" if planned else "") + "\n")
        print(claim3.table(report), end="")
        for p in paths:
            print(f"wrote {p}")
    return 0
