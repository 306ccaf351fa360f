"""Regenerate the generated tables in README.md (between their markers) from fresh runs and committed outputs.

Run after a change that alters a measured number: `python scripts/update_readme.py`.
tests/test_reproduce.py and tests/test_compare.py fail until the README matches the code's output.
"""

from pathlib import Path

from acrobot_mj.studies.reproduce import claims_markdown, reproduce

README = Path(__file__).resolve().parents[1] / "README.md"


def replace_block(text: str, name: str, body: str) -> str:
    start, end = f"<!-- {name}:start -->\n", f"<!-- {name}:end -->"
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return head + start + body + end + tail


def main() -> None:
    text = README.read_text()
    text = replace_block(text, "claims", claims_markdown(reproduce()))
    # the full comparison takes tens of minutes: its tables are copied from the committed output of
    # `acrobot-mj compare --jobs 2 --no-video --out-dir docs/compare` (tests/test_compare.py checks the copy)
    text = replace_block(text, "compare", (README.parent / "docs" / "compare" / "compare.md").read_text())
    # the full robustness run takes minutes: its table is copied from the committed output of
    # `acrobot-mj robustness --jobs 2 --out-dir docs/robustness` (tests/test_robustness.py checks the copy)
    text = replace_block(text, "robustness", (README.parent / "docs" / "robustness" / "robustness.md").read_text())
    # and robust2 with the other seed: `acrobot-mj robustness --jobs 2 --seed 1 --controllers robust2
    # --out-dir docs/robustness/seed1`
    text = replace_block(text, "robustness-seed1",
                         (README.parent / "docs" / "robustness" / "seed1" / "robustness.md").read_text())
    # and robust2's parts one by one: `acrobot-mj robustness --jobs 2 --controllers
    # robust2:balancer=lqr,identify=false,leave=3e4 robust2:identify=false,leave=3e4
    # robust2:identify_damping=false,retune_every=none,leave=3e4 robust2:leave=3e4 robust2
    # --out-dir docs/robustness/variants`
    text = replace_block(text, "robustness-variants",
                         (README.parent / "docs" / "robustness" / "variants" / "robustness.md").read_text())
    # and robust2 with a torque limit: `acrobot-mj robustness --jobs 2 --controllers robust2:torque_limit=1000
    # robust2:torque_limit=500 --out-dir docs/robustness/torque_limit`
    text = replace_block(text, "robustness-torque-limit",
                         (README.parent / "docs" / "robustness" / "torque_limit" / "robustness.md").read_text())
    # and with every torque limited to the nominal peak: `acrobot-mj robustness --jobs 2 --controllers
    # robust2:torque_limit=280 --out-dir docs/robustness/torque_limit_280`
    text = replace_block(text, "robustness-torque-limit-280",
                         (README.parent / "docs" / "robustness" / "torque_limit_280" / "robustness.md").read_text())
    # and the sweep that chose robust2's leave threshold, on profiles of their own (seed 11):
    # `acrobot-mj robustness --jobs 2 --controllers robust2:leave=3e4 robust2:leave=1e5 robust2:leave=3e5 robust2
    # robust2:leave=3e6 --categories perturbation --profiles 200 --seed 11 --out-dir docs/robustness/leave_sweep`
    text = replace_block(text, "robustness-leave-sweep",
                         (README.parent / "docs" / "robustness" / "leave_sweep" / "robustness.md").read_text())
    README.write_text(text)
    print(f"updated {README}")


if __name__ == "__main__":
    main()
