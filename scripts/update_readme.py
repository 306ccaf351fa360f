"""Regenerate the generated tables of the docs pages and of README.md (between their markers) from fresh runs and
committed outputs.

Run after a change that alters a measured number: `python scripts/update_readme.py`. The docs pages hold the full
tables; each marked table of README.md is a headline of the docs table of the same name: its columns, and the rows
whose first cell it already lists, copied from the full table (or, for a row it lacks, from another table of the
same page with those columns: a run beside it). tests/test_reproduce.py, tests/test_compare.py,
tests/test_robustness.py, tests/test_claim3.py and tests/test_readme.py fail until the pages match.
"""

import re
from pathlib import Path

import json

from acrobot_mj.studies.bench import performance_markdown
from acrobot_mj.studies.reproduce import claims_markdown, reproduce

ROOT = Path(__file__).resolve().parents[1]
README, DOCS = ROOT / "README.md", ROOT / "docs"
ROBUSTNESS = DOCS / "robustness"


def replace_block(text: str, name: str, body: str) -> str:
    start, end = f"<!-- {name}:start -->\n", f"<!-- {name}:end -->"
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return head + start + body + end + tail


def block(text: str, name: str) -> str:
    return text.split(f"<!-- {name}:start -->\n", 1)[1].split(f"<!-- {name}:end -->", 1)[0]


def _cells(row: str) -> list[str]:
    return [c.strip() for c in re.split(r"(?<!\\)\|", row.strip())[1:-1]]


def headline(short: str, full: str) -> str:
    """The table ``short`` rebuilt from the rows of the tables of ``full``: the same columns, and the rows of
    ``full`` (in its order, first table first) whose first cell is a first cell of ``short``."""
    lines = short.strip().splitlines()
    columns, keys = _cells(lines[0]), [_cells(row)[0] for row in lines[2:]]
    rows, seen = [], set()
    for table in re.findall(r"^(\|.*\|\n\|[-|: ]+\|\n(?:\|.*\|\n)*)", full, re.M):
        header = _cells(table.splitlines()[0])
        if not set(columns) <= set(header):
            continue
        for row in table.splitlines()[2:]:
            cells = _cells(row)
            if cells[0] in keys and cells[0] not in seen:
                seen.add(cells[0])
                rows.append("| " + " | ".join(cells[header.index(c)] for c in columns) + " |")
    if seen != set(keys):
        raise SystemExit(f"no row {sorted(set(keys) - seen)} with the columns {columns} in the full table")
    return "\n".join(lines[:2] + rows) + "\n"


#: docs page -> (block name, its body): the full tables
def claim3_tables() -> tuple[str, str]:
    """docs/claim3/claim3.md's two tables: the paper's method, and the planner beside it."""
    first, second = (DOCS / "claim3" / "claim3.md").read_text().split("\n\n", 1)
    return first + "\n", second


def full_tables() -> dict:
    return {
        DOCS / "reproduction.md": {"claims": claims_markdown(reproduce())},
        # the full comparison takes minutes: its tables are copied from the committed output of
        # `acrobot-mj compare --no-video --out-dir docs/compare` (tests/test_compare.py checks the copy)
        DOCS / "comparison.md": {"compare": (DOCS / "compare" / "compare.md").read_text()},
        # written by `acrobot-mj claim3 --out-dir docs/claim3` (about 30 minutes on 2 cores; tests/test_claim3.py)
        DOCS / "more-links.md": dict(zip(("claim3", "claim3-planner"), claim3_tables())),
        # the full robustness runs take minutes each: their tables are copied from the committed outputs
        # (tests/test_robustness.py checks the copies and names the command of each):
        DOCS / "robustness.md": {
            "robustness": (ROBUSTNESS / "robustness.md").read_text(),  # --jobs 2 --out-dir docs/robustness
            "robustness-seed1": (ROBUSTNESS / "seed1" / "robustness.md").read_text(),  # robust2, --seed 1
            "robustness-variants": (ROBUSTNESS / "variants" / "robustness.md").read_text(),  # robust2's parts
            "robustness-torque-limit": (ROBUSTNESS / "torque_limit" / "robustness.md").read_text(),
            "robustness-torque-limit-280": (ROBUSTNESS / "torque_limit_280" / "robustness.md").read_text(),
            "robustness-leave-sweep": (ROBUSTNESS / "leave_sweep" / "robustness.md").read_text(),  # seed 11
        },
        # `acrobot-mj robustness --arm double-pendulum-c1 --unscaled ...` (docs/double-pendulum.md gives it)
        DOCS / "double-pendulum.md": {
            "double-pendulum-robustness": (DOCS / "double-pendulum" / "robustness" / "robustness.md").read_text()},
        # `acrobot-mj bench --json > docs/performance/bench.json` on a quiet machine (tests/test_bench.py)
        DOCS / "performance.md": {
            "performance": performance_markdown(json.loads((DOCS / "performance" / "bench.json").read_text()))},
    }


def main() -> None:
    pages = {}
    for page, blocks in full_tables().items():
        text = page.read_text()
        for name, body in blocks.items():
            text = replace_block(text, name, body)
        pages[page] = text
    pages.setdefault(DOCS / "search.md", (DOCS / "search.md").read_text())  # checked by tests/test_search.py
    text = README.read_text()
    for name in re.findall(r"^<!-- ([\w-]+):start -->$", text, re.M):
        source = [t for t in pages.values() if f"<!-- {name}:start -->" in t]
        if len(source) != 1:
            raise SystemExit(f"README block {name!r}: no docs page holds its full table")
        # the rows of the docs table of the same name, then rows of the page's other tables (a run beside it)
        text = replace_block(text, name, headline(block(text, name), block(source[0], name) + source[0]))
    pages[README] = text
    for page, text in pages.items():
        if page.read_text() != text:
            page.write_text(text)
            print(f"updated {page.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
