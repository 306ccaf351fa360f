"""``acrobot-mj arms``: the built-in arms listed, and each one's TOML (--show NAME) loads back to the same arm."""

from __future__ import annotations

import pytest

from acrobot_mj.arm.builtin import ARMS
from acrobot_mj.arm.description import loads_toml


@pytest.mark.parametrize("name", list(ARMS))
def test_the_shown_toml_of_every_builtin_arm_loads_back_to_that_arm(main_cli, name):
    rc, out, err = main_cli("arms", "--show", name)
    assert rc == 0 and err == ""
    assert loads_toml(out, source=name) == ARMS[name]


def test_arms_lists_every_builtin_arm_with_its_links_and_joints(main_cli):
    rc, out, err = main_cli("arms")
    assert rc == 0 and err == ""
    rows = [line.split() for line in out.splitlines()]
    assert [r[0] for r in rows] == list(ARMS)
    for row, arm in zip(rows, ARMS.values()):
        assert row[1:4] == [str(arm.n), "links", "-".join(arm.joints)]


def test_an_unknown_arm_is_one_line_and_exit_2(main_cli):
    rc, out, err = main_cli("arms", "--show", "nope")
    assert rc == 2 and out == ""
    assert err == f"acrobot-mj arms: error: no built-in arm 'nope'; built-in: {', '.join(ARMS)}\n"
