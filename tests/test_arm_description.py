"""The arm description: validation, the TOML file and its refusals, built-in arms, AcrobotParams conversion."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from acrobot_mj import PAPER, PAPER_PRINTED, ParameterError
from acrobot_mj.arm import ARMS, Arm, Link, arm_from, load_toml, loads_toml, to_toml
from acrobot_mj.arm.builtin import builtin_toml_path

REPO = Path(__file__).resolve().parents[1]

GOOD = """\
name = "three-link arm, passive first joint"
gravity = 9.8                 # m/s^2
[[links]]                     # link 1, at the base
mass = 1.0                    # kg
length = 1.0                  # m, from this link's joint to the next joint
com = 0.5                     # m, from this link's joint to its centre of mass
inertia = 0.0833              # kg m^2, about the centre of mass
joint = "passive"             # the joint at this link's base: "passive" or "active"
[[links]]
mass = 1.0
length = 1.0
com = 0.5
inertia = 0.0833
joint = "active"
[[links]]
mass = 1.0
length = 1.0
com = 0.5
inertia = 0.0833
joint = "active"
damping = 0.1
friction = 0.05
torque_limit = 50
"""


def _link(**kw):
    return Link(**{"mass": 1.0, "length": 1.0, "com": 0.5, "inertia": 0.0833, "joint": "active", **kw})


def test_the_documented_format_loads(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text(GOOD)
    arm = load_toml(path)
    assert arm.n == 3 and arm.joints == ("passive", "active", "active")
    assert arm.active == (1, 2) and arm.passive == (0,)
    assert arm.gravity == 9.8 and arm.name == "three-link arm, passive first joint"
    assert arm.links[2] == Link(mass=1.0, length=1.0, com=0.5, inertia=0.0833, joint="active", damping=0.1,
                                friction=0.05, torque_limit=50.0)
    assert arm.links[0].damping == 0.0 and arm.links[0].torque_limit is None
    assert isinstance(arm.links[2].torque_limit, float)  # TOML's integer 50 became a float


def test_toml_round_trip_of_every_builtin_arm():
    for arm in ARMS.values():
        assert loads_toml(to_toml(arm)) == arm


def test_numpy_scalars_are_accepted_and_become_floats():
    link = Link(mass=np.float32(1.5), length=np.int64(2), com=np.float64(1.0), inertia=np.float64(0.5),
                joint="active", torque_limit=np.int32(3))
    assert all(type(getattr(link, f)) is float for f in ("mass", "length", "com", "inertia", "torque_limit"))
    arm = Arm(links=[_link(joint="passive"), link], gravity=np.float64(9.81))
    assert type(arm.gravity) is float and isinstance(arm.links, tuple)
    hash(arm)  # immutable and hashable
    with pytest.raises(dataclasses.FrozenInstanceError):
        arm.gravity = 1.0


def test_builtin_arms():
    assert set(ARMS) >= {"paper", "paper-printed", "pendubot", "three-link-passive-first",
                         "three-link-passive-middle", "four-link-mixed"}
    assert ARMS["paper"].to_params() == PAPER and ARMS["paper"].links[0].inertia == 0.0833
    assert ARMS["paper-printed"].to_params() == PAPER_PRINTED and ARMS["paper-printed"].links[0].inertia == 0.083
    pend = ARMS["pendubot"]
    assert pend.joints == ("active", "passive")
    for a, b in zip(pend.links, ARMS["paper"].links):  # the paper's links, joints swapped
        assert dataclasses.replace(a, joint="passive") == dataclasses.replace(b, joint="passive")
    assert ARMS["three-link-passive-first"].joints == ("passive", "active", "active")
    assert ARMS["three-link-passive-middle"].joints == ("active", "passive", "active")
    assert ARMS["three-link-passive-pair"].joints == ("passive", "passive", "active")
    assert ARMS["four-link-passive-middle-pair"].joints == ("active", "passive", "passive", "active")
    four = ARMS["four-link-mixed"]
    assert four.n == 4 and set(four.joints) == {"passive", "active"}
    # the stated source of the multi-link numbers: uniform rods, com = L / 2, J = m L^2 / 12
    for name in ("three-link-passive-first", "three-link-passive-middle", "four-link-mixed", "three-link-passive-pair",
                 "four-link-passive-middle-pair"):
        for link in ARMS[name].links:
            assert link.com == link.length / 2
            assert link.inertia == pytest.approx(link.mass * link.length**2 / 12, rel=5e-4)
    assert four.links[0].inertia == 0.75**3 / 12  # exact


def test_arm_from_resolves_names_files_and_arms(tmp_path):
    assert arm_from("pendubot") is ARMS["pendubot"]
    assert arm_from(ARMS["paper"]) is ARMS["paper"]
    path = builtin_toml_path("four-link-mixed")
    assert arm_from(path) == arm_from(str(path)) == ARMS["four-link-mixed"]
    with pytest.raises(ParameterError, match=r"built-in name \(paper, paper-printed, pendubot, .*\) or a .toml"):
        arm_from("papr")
    with pytest.raises(ParameterError, match=r"^nope\.toml: no such file$"):
        arm_from("nope.toml")


def test_params_conversion():
    assert Arm.from_params(PAPER).to_params() == PAPER
    assert Arm.from_params(PAPER.replace(m2=1.3)).links[1].mass == 1.3
    with pytest.raises(ParameterError, match=r"joints \('active', 'passive'\)"):
        ARMS["pendubot"].to_params()
    with pytest.raises(ParameterError, match="no damping, friction or torque limit"):
        Arm(links=(_link(joint="passive"), _link(damping=0.1))).to_params()
    with pytest.raises(ParameterError, match="not a valid AcrobotParams: l1"):
        Arm(links=(_link(joint="passive", com=0.0), _link())).to_params()


# --- every refused file, with its one-line message --------------------------------------------------------

LINK2 = GOOD.split("[[links]]\n")[1]  # the second link's table body (link 1's header has a comment)


def _with_link2(text: str) -> str:
    return GOOD.replace(LINK2, text, 1)


REFUSED = {
    "unknown top-level key": (GOOD.replace("gravity = 9.8", "gravity = 9.8\ncolour = 'red'"),
                              "arm.toml: unknown key 'colour' (allowed: name, gravity, links)"),
    "unknown link key": (_with_link2(LINK2 + "mas = 1.0\n"),
                         "arm.toml: link 2: unknown key 'mas' (allowed: mass, length, com, inertia, joint, damping,"
                         " friction, torque_limit)"),
    "missing link field": (_with_link2(LINK2.replace("inertia = 0.0833\n", "")),
                           "arm.toml: link 2: missing 'inertia' (moment of inertia about the centre of mass (hinge"
                           " axis))"),
    "missing gravity": (GOOD.replace("gravity = 9.8                 # m/s^2\n", ""), "arm.toml: missing 'gravity'"),
    "missing name": (GOOD.replace('name = "three-link arm, passive first joint"\n', ""), "arm.toml: missing 'name'"),
    "negative mass": (_with_link2(LINK2.replace("mass = 1.0", "mass = -1")),
                      "arm.toml: link 2: mass must be > 0 [kg], got -1"),
    "zero length": (_with_link2(LINK2.replace("length = 1.0", "length = 0.0")),
                    "arm.toml: link 2: length must be > 0 [m], got 0.0"),
    "com beyond the link": (_with_link2(LINK2.replace("com = 0.5", "com = 1.5")),
                            "arm.toml: link 2: com must lie on the link, in [0, length] = [0, 1.0] m, got 1.5"),
    "negative com": (_with_link2(LINK2.replace("com = 0.5", "com = -0.1")),
                     "arm.toml: link 2: com must lie on the link, in [0, length] = [0, 1.0] m, got -0.1"),
    "zero inertia": (_with_link2(LINK2.replace("inertia = 0.0833", "inertia = 0")),
                     "arm.toml: link 2: inertia must be > 0 [kg m^2], got 0"),
    "one link": (GOOD.split("[[links]]\n")[0], "arm.toml: links: an arm needs at least 2 links, got 1"),
    "no active joint": (GOOD.replace('joint = "active"', 'joint = "passive"').replace("torque_limit = 50\n", ""),
                        "arm.toml: links: no active joint; at least one joint must be 'active'"),
    "no passive joint": (GOOD.replace('joint = "passive"', 'joint = "active"'),
                         "arm.toml: links: no passive joint; at least one joint must be 'passive' (else it is not"
                         " underactuated)"),
    "bad joint kind": (_with_link2(LINK2.replace('joint = "active"', 'joint = "motor"')),
                       "arm.toml: link 2: joint must be 'passive' or 'active', got 'motor'"),
    "joint of the wrong type": (_with_link2(LINK2.replace('joint = "active"', "joint = 1")),
                                "arm.toml: link 2: joint must be 'passive' or 'active', got 1"),
    "mass of the wrong type": (_with_link2(LINK2.replace("mass = 1.0", 'mass = "1.0"')),
                               "arm.toml: link 2: mass must be a number [kg], got '1.0'"),
    "boolean mass": (_with_link2(LINK2.replace("mass = 1.0", "mass = true")),
                     "arm.toml: link 2: mass must be a number [kg], got True"),
    "name of the wrong type": (GOOD.replace('name = "three-link arm, passive first joint"', "name = 3"),
                               "arm.toml: name must be a string, got 3"),
    "links not tables": (GOOD.split("[[links]]")[0] + "links = [1, 2]\n",
                         "arm.toml: links must be an array of tables ([[links]] sections)"),
    "infinite length": (_with_link2(LINK2.replace("length = 1.0", "length = inf")),
                        "arm.toml: link 2: length must be a finite number [m], got inf"),
    "nan gravity": (GOOD.replace("gravity = 9.8", "gravity = nan"),
                    "arm.toml: gravity must be a finite number [m/s^2], got nan"),
    "non-positive gravity": (GOOD.replace("gravity = 9.8", "gravity = -9.8"),
                             "arm.toml: gravity must be > 0 [m/s^2], got -9.8"),
    "negative damping": (_with_link2(LINK2 + "damping = -0.1\n"),
                         "arm.toml: link 2: damping must be >= 0 [N m s/rad], got -0.1"),
    "negative friction": (_with_link2(LINK2 + "friction = -1\n"),
                          "arm.toml: link 2: friction must be >= 0 [N m], got -1"),
    "torque limit on a passive joint": (GOOD.replace('joint = "passive"             #',
                                                     'torque_limit = 5.0\njoint = "passive" #'),
                                        "arm.toml: link 1: torque_limit is for active joints only; this joint is"
                                        " passive"),
    "zero torque limit": (GOOD.replace("torque_limit = 50", "torque_limit = 0"),
                          "arm.toml: link 3: torque_limit must be > 0 [N m], got 0"),
    "overflowing length": (_with_link2(LINK2.replace("length = 1.0", "length = 1e200")),
                           "arm.toml: link 2: length must lie in [0.001, 1000] m, the range of arms this package"
                           " models, got 1e+200"),
    "huge mass": (_with_link2(LINK2.replace("mass = 1.0", "mass = 1e300")),
                  "arm.toml: link 2: mass must lie in [0.001, 1000] kg, the range of arms this package models,"
                  " got 1e+300"),
    "tiny inertia": (_with_link2(LINK2.replace("inertia = 0.0833", "inertia = 1e-300")),
                     "arm.toml: link 2: inertia must lie in [0.001, 1000] kg m^2, the range of arms this package"
                     " models, got 1e-300"),
    "huge gravity": (GOOD.replace("gravity = 9.8", "gravity = 1e200"),
                     "arm.toml: gravity must lie in [0.001, 1000] m/s^2, the range of arms this package models,"
                     " got 1e+200"),
    "huge damping": (_with_link2(LINK2 + "damping = 1e300\n"),
                     "arm.toml: link 2: damping must lie in [0, 1000] N m s/rad, the range of arms this package"
                     " models, got 1e+300"),
    "huge torque limit": (GOOD.replace("torque_limit = 50", "torque_limit = 1e300"),
                          "arm.toml: link 3: torque_limit must lie in (0, 1000] N m, the range of arms this"
                          " package models, got 1e+300"),
    "byte-order mark": ("\ufeff" + GOOD,
                        "arm.toml: not valid TOML: the file starts with a UTF-8 byte-order mark (BOM), which TOML"
                        " does not allow; save it as UTF-8 without BOM"),
    "TOML syntax error": (GOOD.replace("mass = 1.0", "mass 1.0", 1),
                          "arm.toml: not valid TOML: Expected '=' after a key in a key/value pair (at line 4,"
                          " column 6)"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_bad_file_is_refused_with_one_line_naming_file_link_and_field(tmp_path, case):
    text, message = REFUSED[case]
    path = tmp_path / "arm.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ParameterError) as err:
        load_toml(path)
    got = str(err.value).replace(str(tmp_path) + "/", "")
    assert got == message
    assert "\n" not in got


def test_missing_unreadable_and_non_utf8_files(tmp_path):
    with pytest.raises(ParameterError, match=r"missing\.toml: no such file$"):
        load_toml(tmp_path / "missing.toml")
    with pytest.raises(ParameterError, match=r"is a directory, not a TOML file$"):
        load_toml(tmp_path)
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(GOOD.replace("three-link", "tr\xe8s").encode("latin-1"))
    with pytest.raises(ParameterError, match=r"latin1\.toml: not valid TOML: the file is not UTF-8 text$"):
        load_toml(bad)


def test_the_good_file_passes_so_each_refusal_above_is_due_to_its_one_change(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text(GOOD)
    load_toml(path)
    for case, (text, _) in REFUSED.items():
        assert text != GOOD, case


def test_constructor_validation_without_a_file():
    with pytest.raises(ParameterError, match=r"^link 2: must be a Link, got dict$"):
        Arm(links=(_link(joint="passive"), {"mass": 1}))
    with pytest.raises(ParameterError, match="mass must be > 0"):
        _link(mass=0.0)
    with pytest.raises(ParameterError, match="com must lie on the link"):
        _link(com=1.0000001)
    _link(com=0.0), _link(com=1.0)  # the ends of the link are allowed
    with pytest.raises(ParameterError, match="unknown arm field"):
        ARMS["paper"].replace(mass=1.0)
    assert ARMS["paper"].replace(gravity=1.62).gravity == 1.62
    assert ARMS["paper"].reach == 3.0


def test_shipped_toml_files_are_the_package_data():
    for name in ("three-link-passive-first", "three-link-passive-middle", "four-link-mixed", "three-link-passive-pair",
                 "four-link-passive-middle-pair"):
        path = builtin_toml_path(name)
        assert path == REPO / "models" / f"{name}.toml"
        assert load_toml(path) == ARMS[name]
        assert "m L^2 / 12" in path.read_text()  # the stated source of the numbers
