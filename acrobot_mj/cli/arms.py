"""``acrobot-mj arms``: the built-in arms, and the TOML description of one (``--show NAME``)."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("arms", help="list the built-in arms; --show NAME prints one as a TOML file",
                       description="The built-in arms (--arm NAME) with their links and joints. --show NAME prints"
                       " the arm as the TOML of docs/arm-format.md, to edit and load with --arm FILE.toml.")
    p.add_argument("--show", metavar="NAME", default=None, help="print this built-in arm's TOML description")
    p.set_defaults(handler="arms")  # acrobot_mj.cli.run.arms runs it
