"""The reproduction: every claim of the paper against what we measure, the figures and the README table."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from acrobot_mj import PAPER, PAPER_PRINTED
from acrobot_mj.controllers.paper import stabilizer_gain
from acrobot_mj.studies.reproduce import PAPER_K, claims_markdown, reproduce, settle_time, write_outputs

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rep():
    return reproduce()


@pytest.fixture(scope="module")
def claims(rep):
    return {c.key: c for c in rep.claims}


def test_gain_claim(claims):
    c = claims["gain_K"]
    assert c.holds is True
    np.testing.assert_array_equal(np.round(c.values["K"], 4), PAPER_K)
    np.testing.assert_allclose(c.values["K_printed_J1"], stabilizer_gain(PAPER_PRINTED), rtol=1e-12)
    assert c.values["max_abs_diff_printed_J1"] > 0.2


def test_no_singularity_claim(claims):
    assert claims["h2_positive"].holds is True and claims["h2_positive"].values["min_h2"] > 0


def test_trajectory_claims(claims):
    assert claims["trajectory_start_angle"].holds is True
    assert claims["trajectory_start_angle"].values["q2bar0_printed"] == pytest.approx(-2 * math.pi * (1 - math.sqrt(0.75)))
    c = claims["trajectory_start_velocity"]
    assert c.holds is False
    assert c.values["v0_26"] == pytest.approx(-2 * math.pi * (5 - 0.5 * 9))
    assert c.values["v0_23"] == pytest.approx(-2 * math.pi * (8 - 0.5 * 4))


def test_p23_claims(rep, claims):
    assert claims["p23_no_switch"].holds is True and not rep.run23.summary.switched
    t = claims["p23_elbow_settles"].values["elbow_settle_time"]
    assert claims["p23_elbow_settles"].holds is True and 1.0 <= t <= 3.0
    # independently: at every sample after t the elbow is inside its part of the box, just before it is not
    log = rep.run23.log
    after = log.t >= t
    assert np.all(np.abs(log.z[after, 1] + 2 * math.pi) <= 0.05) and np.all(np.abs(log.z[after, 3]) <= 0.1)
    k = np.searchsorted(log.t, t) - 1
    assert abs(log.z[k, 1] + 2 * math.pi) > 0.05 or abs(log.z[k, 3]) > 0.1


def test_p26_claims(rep, claims):
    assert claims["p26_switch_time"].holds is True
    assert claims["p26_switch_time"].values["switch_time"] == rep.controller26.switch.time
    assert claims["p26_balanced"].holds is True
    assert claims["p26_peak_torque"].holds is True
    assert claims["p26_peak_torque"].values["peak_torque"] == pytest.approx(np.max(np.abs(rep.run26.log.tau)))
    assert claims["p26_faster_than_ref11"].holds is True


def test_mujoco_vs_scipy_row(claims):
    v = claims["mujoco_vs_scipy"].values
    assert abs(v["switch_time_difference"]) <= 1e-3
    assert v["max_preswitch_state_difference"] < 1e-6


def test_settle_time_on_a_synthetic_signal():
    t = np.linspace(0, 10, 1001)
    x = np.exp(-t)[:, None]
    assert settle_time(t, x, [0.0], [math.exp(-2.0)]) == pytest.approx(2.0, abs=0.011)
    assert settle_time(t, 1 + x, [0.0], [0.1]) is None


def test_outputs_written(rep, tmp_path):
    import matplotlib.image

    paths = write_outputs(rep, tmp_path / "out")
    for key in ("fig2", "fig4", "fig5", "fig6"):
        img = matplotlib.image.imread(paths[key])
        assert img.shape[0] > 300 and img.shape[1] > 300
        assert img[..., :3].std() > 0.05  # not blank
    data = json.loads(paths["claims_json"].read_text())
    assert data["p26"]["switched"] is True and data["p23"]["switched"] is False
    assert set(data["claims"]) == {c.key for c in rep.claims}
    assert paths["claims_md"].read_text() == claims_markdown(rep)
    assert not list((tmp_path / "out").glob("*.part"))


def test_readme_holds_the_generated_claims_table(rep):
    """docs/reproduction.md's claims table is the output of the code (regenerate with scripts/update_readme.py;
    the front page's headline rows of it are checked in tests/test_readme.py)."""
    from test_readme import marked_block

    table = marked_block(REPO / "docs" / "reproduction.md", "claims")
    assert table.strip() == claims_markdown(rep).strip()
