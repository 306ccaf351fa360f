import math

import numpy as np
import pytest

from acrobot_mj import PAPER, PAPER_PRINTED, AcrobotParams, ParameterError
from acrobot_mj.arm.params import MAX_VALUE, MIN_VALUE

FIELDS = ["m1", "m2", "L1", "L2", "l1", "l2", "J1", "J2", "g"]


def test_paper_values_are_21_with_the_reproducing_J1_and_g():
    assert PAPER.as_dict() == dict(m1=1.0, m2=1.0, L1=1.0, L2=2.0, l1=0.5, l2=1.0, J1=0.0833, J2=0.33, g=9.8)
    assert PAPER_PRINTED.replace(J1=0.0833) == PAPER
    assert PAPER_PRINTED.J1 == 0.083


def test_immutable_and_hashable():
    with pytest.raises(AttributeError):
        PAPER.m1 = 2.0
    assert hash(PAPER) == hash(AcrobotParams())


@pytest.mark.parametrize("name", FIELDS)
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, -math.inf])
def test_non_positive_or_non_finite_refused_with_field_name(name, bad):
    with pytest.raises(ParameterError, match=rf"^{name} \(.*must be finite and > 0"):
        PAPER.replace(**{name: bad})


@pytest.mark.parametrize("name", FIELDS)
def test_non_numbers_refused(name):
    with pytest.raises(ParameterError, match=rf"^{name} must be a real number"):
        PAPER.replace(**{name: "1"})


@pytest.mark.parametrize("j, length", [(1, 1.0), (2, 2.0)])
def test_centre_of_mass_outside_link_refused(j, length):
    with pytest.raises(ParameterError, match=rf"l{j} .* must lie on the link, in \(0, L{j}\] = \(0, {length:g}\] m"):
        PAPER.replace(**{f"l{j}": length * 1.01})
    assert getattr(PAPER.replace(**{f"l{j}": length}), f"l{j}") == length  # the closed end is allowed


def test_unknown_field_refused():
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) \['m3'\]"):
        PAPER.replace(m3=1.0)


def test_parameter_error_is_a_value_error():
    with pytest.raises(ValueError):
        AcrobotParams(m1=-1)


@pytest.mark.parametrize("value", [np.float32(1.5), np.float64(1.5), np.int64(2), np.int32(2)])
def test_numpy_real_scalars_are_accepted_as_floats(value):
    p = AcrobotParams(m1=value)
    assert p.m1 == float(value) and type(p.m1) is float
    assert p == AcrobotParams(m1=float(value))


def test_numpy_bool_is_refused():
    with pytest.raises(ParameterError, match=r"^m1 must be a real number"):
        AcrobotParams(m1=np.bool_(True))


@pytest.mark.parametrize("name", FIELDS)
@pytest.mark.parametrize("bad", [1e300, 1e-300, MAX_VALUE * 1.01, MIN_VALUE / 1.01])
def test_absurd_magnitudes_are_refused_with_field_name(name, bad):
    change = {name: bad}
    if name in ("L1", "L2"):  # keep the centre of mass on the link, so that only the magnitude is wrong
        change[f"l{name[1]}"] = min(bad, MIN_VALUE)
    with pytest.raises(ParameterError, match=rf"^{name} \(.*\) must lie in \[0.001, 1000\]"):
        PAPER.replace(**change)


def test_every_arm_within_the_bounds_gives_a_gain_or_a_parameter_error_and_no_numpy_warning():
    """Random arms (log-uniform in the bounds, and corners of the box): the linearization and pole placement
    either work or refuse with ParameterError; no overflow, division by zero or invalid value on the way."""
    import warnings

    from acrobot_mj.controllers.paper import stabilizer_gain

    rng = np.random.default_rng(14)
    outcomes = {"gain": 0, "refused": 0}
    for i in range(300):
        if i % 3:
            v = np.exp(rng.uniform(np.log(MIN_VALUE), np.log(MAX_VALUE), len(FIELDS)))
        else:
            v = np.where(rng.random(len(FIELDS)) < 0.5, MIN_VALUE, MAX_VALUE)
        d = dict(zip(FIELDS, v))
        d["l1"], d["l2"] = min(d["l1"], d["L1"]), min(d["l2"], d["L2"])
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                K = stabilizer_gain(AcrobotParams(**d))
                assert np.all(np.isfinite(K))
                outcomes["gain"] += 1
            except ParameterError:
                outcomes["refused"] += 1
    assert outcomes["gain"] > 0 and outcomes["refused"] > 0
