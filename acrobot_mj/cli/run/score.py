"""The handler of ``acrobot-mj score``: the double_pendulum simulation leaderboard v2 criteria and score of controllers on an arm."""

from __future__ import annotations

from acrobot_mj.cli._common import print_json
from acrobot_mj.files import atomic_write
from acrobot_mj.studies.leaderboard import leaderboard_markdown, read_page, score_runs, splice_table, their_entries
from acrobot_mj.studies.robustness.report import read_json
from acrobot_mj.studies.robustness.setup import Setup


def outputs(args) -> list:
    return [args.table] if args.table else []


def _robustness_rows(path) -> dict:
    """The ``controllers`` of a ``robustness.json`` written by ``acrobot-mj robustness --out-dir``
    (:func:`acrobot_mj.studies.robustness.report.read_json`): name -> ``{"overall", "categories": {c: {"score"}}}``."""
    return read_json(path)["controllers"]


def run(args) -> int:
    setup = Setup.of(args.arm)
    robustness = _robustness_rows(args.robustness_json) if args.robustness_json else None
    page = read_page(args.table) if args.table else None  # checked before the runs
    specs = list(dict.fromkeys(args.controllers))
    results = score_runs(specs, arm=setup.arm)
    if args.table:
        table = leaderboard_markdown(their_entries(), ours_simulation=results, ours_robustness=robustness,
                                     arm_name=args.arm or "paper")
        text = splice_table(page, table)
        atomic_write(args.table, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    if args.json:
        print_json({"arm": setup.arm.name, "torque_limit": setup.torque_limit, "controllers": results})
        return 0
    limit = "none" if setup.torque_limit is None else f"{setup.torque_limit:g} N m"
    print(f"arm: {setup.arm.name}; elbow torque limit: {limit}; 10 s at 2 ms from hanging at rest, by their"
          " simulator's step (the controller once per step, its torque held over the step)")
    print("| controller | success | swing-up time [s] | energy [J] | torque cost | smoothness [N m] | velocity cost"
          " | max torque [N m] | score v2 |")
    print("|---" * 9 + "|")
    for e in results.values():
        c = e["criteria"]
        if c is None:
            print(f"| {e['label']} | diverged | - | - | - | - | - | - | 0.000 |")
            continue
        print(f"| {e['label']} | {int(c['success'])} | {c['swingup_time']:.3f} | {c['energy']:.2f} | {c['tau_cost']:.2f}"
              f" | {c['tau_smoothness']:.4f} | {c['velocity_cost']:.1f} | {c['max_tau']:.1f} | {e['score']:.3f} |")
    if args.table:
        print(f"wrote {args.table}")
    return 0
