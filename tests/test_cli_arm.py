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
    (tmp_path / "arm.toml").write_text(text, encoding="utf-8")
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


def _strict_json(text: str) -> dict:
    """JSON as the standard defines it: NaN and Infinity are refused."""
    def refuse(name):
        raise AssertionError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def _chain(n: int, **link) -> str:
    """The TOML of an n-link arm, joints alternating passive, active, with the given link fields."""
    from acrobot_mj.arm import Arm, Link

    fields = {"mass": 1.0, "length": 1.0, "com": 0.5, "inertia": 0.0833, **link}
    return to_toml(Arm(links=tuple(Link(**fields, joint=("passive", "active")[i % 2]) for i in range(n)),
                       name=f"{n}-link chain"))


@pytest.mark.parametrize("json_flag", [[], ["--json"]])
def test_check_refuses_an_arm_whose_numbers_overflow_in_one_line(tmp_path, json_flag):
    from test_cli import cli

    (tmp_path / "arm.toml").write_text(_chain(2).replace("length = 1.0", "length = 1e200", 1))
    rc, out, err = cli("check", "--arm", "arm.toml", "--samples", "10", *json_flag, cwd=tmp_path)
    assert rc == 2 and out == "" and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and "length must lie in" in err and "1e+200" in err


@pytest.mark.parametrize("arm", [{"n": 20}, {"n": 6, "mass": 1000.0, "inertia": 0.001}], ids=["20-link", "heavy-thin"])
def test_check_of_an_ill_conditioned_arm_reports_the_conditioning(tmp_path, arm, main_cli):
    """A 20-link chain and a 6-link chain of heavy links of tiny inertia (mass matrix condition numbers ~1e4 to
    1e5): the report gives the condition number, the bound each check was held to, scaled where round-off
    allows no more, and says so; the JSON is standard JSON. (``main`` in this process: conftest's ``main_cli``.)"""
    (tmp_path / "arm.toml").write_text(_chain(**arm))
    args = ("check", "--arm", "arm.toml", "--samples", "100", "--seed", "2")
    rc, out, err = main_cli(*args, "--json", cwd=tmp_path)
    rep = _strict_json(out)
    assert rc in (0, 1) and err == ""
    assert rep["mass_matrix_condition"] >= 1.0
    for key, bound in BOUNDS.items():
        assert rep["bounds"][key] >= bound  # never tighter than the paper's arm's
    assert rep["bounds"] != BOUNDS  # some bound scaled to the round-off of this arm
    assert rc == (0 if all(rep[k] <= rep["bounds"][k] for k in BOUNDS if k not in rep["not_checkable"]) else 1)
    rc_text, text, _ = main_cli(*args, cwd=tmp_path)
    assert rc_text == rc
    assert "condition number" in text and "round-off" in text
    assert len(text.splitlines()) < 20


def test_check_of_a_well_conditioned_arm_keeps_the_paper_bounds(tmp_path, main_cli):
    rc, out, err = main_cli("check", "--samples", "50", "--seed", "2", "--json")
    rep = _strict_json(out)
    assert rc == 0 and rep["bounds"] == BOUNDS and rep["not_checkable"] == []
    assert 1.0 <= rep["mass_matrix_condition"] < 100
