"""--arm on the command line: any arm's cross-checks, refused arm files in one line, and the paper's commands
on two-link Acrobots only."""

import json

import pytest
from test_arm_description import REFUSED

from acrobot_mj.arm import ARMS, to_toml
from acrobot_mj.arm.paper_check import BOUNDS


@pytest.mark.parametrize("name", ["three-link-passive-first", "four-link-mixed"])
def test_check_of_an_arm_file_passes_at_the_two_link_bounds(tmp_path, name, main_cli):
    """`check --arm FILE.toml --json` for a three- and a four-link arm with mixed joints: every error within the
    bounds of the paper's arm's check, with the same keys."""
    path = tmp_path / "arm.toml"
    path.write_text(to_toml(ARMS[name]))
    rc, out, err = main_cli("check", "--arm", path, "--json", "--samples", "300", "--seed", "4")
    assert rc == 0, err
    rep = json.loads(out)
    assert rep["links"] == ARMS[name].n and rep["mujoco_warnings"] == []
    for key, bound in BOUNDS.items():
        assert rep[key] <= bound, (key, rep[key])
    rc2, out2, _ = main_cli("check", "--json", "--samples", "20", "--seed", "4")
    assert rc2 == 0 and set(BOUNDS) | {"mujoco_version", "samples", "seed"} <= set(json.loads(out2))


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_a_refused_arm_file_is_one_line_exit_2(tmp_path, case, main_cli):
    text, message = REFUSED[case]
    (tmp_path / "arm.toml").write_text(text)
    rc, out, err = main_cli("check", "--arm", "arm.toml", "--json", cwd=tmp_path)
    assert rc == 2 and out == "" and err == f"acrobot-mj check: error: {message}\n", err


def test_the_paper_commands_take_two_link_acrobots_and_refuse_other_arms(tmp_path, main_cli):
    rc, out, err = main_cli("simulate", "--arm", "paper", "--json", "--duration", "5")
    assert rc == 0 and json.loads(out)["switched"] is True
    rc, out, err = main_cli("gains", "--arm", "paper-printed", "--json")
    assert rc == 0 and json.loads(out)["params"]["J1"] == 0.083
    for arm in ("pendubot", "three-link-passive-first"):  # other arms need a plan for each active joint
        rc, out, err = main_cli("simulate", "--arm", arm, "--json")
        assert rc == 2 and out == "" and len(err.splitlines()) == 1 and "needs --plan FILE.json" in err, err
        rc, out, err = main_cli("gains", "--arm", arm, "--json")  # the paper's (25) is the Acrobot's gain
        assert rc == 2 and out == "" and len(err.splitlines()) == 1 and "is not one" in err, err
    rc, out, err = main_cli("simulate", "--arm", "papr")
    assert rc == 2 and "built-in name (paper, paper-printed, pendubot" in err


def test_the_readme_arm_file_is_the_built_in_arm_it_names():
    """docs/conventions.md's TOML example loads, and is the built-in three-link arm with a passive middle joint."""
    import re
    from pathlib import Path

    from acrobot_mj.arm import loads_toml

    readme = (Path(__file__).resolve().parents[1] / "docs" / "conventions.md").read_text()
    blocks = re.findall(r"```toml\n(.*?)```", readme, re.S)
    assert len(blocks) == 1
    arm = loads_toml(blocks[0])
    assert arm == ARMS["three-link-passive-middle"]
