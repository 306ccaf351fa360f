"""The two ways a run changes the arm, named alike in the CLI, the Python API, the README and the robustness
benchmark: the arm (``--param``, ``arm``: the controller is designed for it and it is simulated) and a model
error (``--model-error``, ``model_error=``: the simulated arm differs from the controller's)."""

import json
import re
from pathlib import Path

import pytest

from acrobot_mj import PAPER
from acrobot_mj.studies.robustness.cases import CATEGORIES, cases, model_variation
from acrobot_mj.studies.robustness.runs import disturbed_run
from acrobot_mj.cli import main
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.sim.disturb import Disturbed
from acrobot_mj.errors import ParameterError
from acrobot_mj.sim.runner import simulate

HEAVY = PAPER.replace(m2=1.1)


def P(arm):
    """The AcrobotParams of a two-link arm (its masses, lengths, inertias, g)."""
    return arm.to_params(inertial_only=True)
DURATION = 6.0  # (26) switches at about 4.1 s on the paper's arm and on HEAVY


def run_cli(capsys, *args):
    """``acrobot-mj ARGS`` in this process: (exit status, stdout, stderr)."""
    try:
        rc = main(list(args))
    except SystemExit as exc:  # argparse's usage errors
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def cli_json(capsys, *args):
    rc, out, err = run_cli(capsys, "simulate", "--duration", str(DURATION), "--json", *args)
    assert rc == 0, err
    return json.loads(out)


def test_the_arm_is_the_same_run_from_the_cli_and_from_python(capsys):
    """`simulate --param m2=1.1` and `simulate(HybridController(params=HEAVY))` are one run: the controller is
    designed for the heavier arm and MuJoCo simulates it; both say so."""
    cli = cli_json(capsys, "--param", "m2=1.1")
    py = simulate(HybridController(params=HEAVY), duration=DURATION)
    assert P(py.arm) == HEAVY and P(py.simulated_arm) == HEAVY and py.model_error == {}
    assert cli["switched"] and cli["switch_time"] == py.summary.switch_time
    assert cli["final_error"] == list(py.summary.final_error)
    assert cli["params"] == HEAVY.as_dict() == cli["simulated_params"] and cli["model_error"] == {}
    assert cli["switch_time"] == pytest.approx(4.132, abs=1e-3)  # the README's number
    paper = simulate(HybridController(), duration=DURATION).summary.switch_time
    assert abs(paper - cli["switch_time"]) > 0.01  # the heavier arm is a different run


def test_a_model_error_is_the_same_run_from_the_cli_and_from_python(capsys):
    """`--model-error m2=1.1`, `--model-error m2=x1.1` and `simulate(..., model_error={"m2": 1.1})` are one run:
    the controller designed for (21), the simulated link 2 ten percent heavier; it differs from the arm's run."""
    by_value = cli_json(capsys, "--model-error", "m2=1.1")
    by_factor = cli_json(capsys, "--model-error", "m2=x1.1")
    py = simulate(HybridController(), model_error={"m2": 1.1}, duration=DURATION)
    whole = simulate(HybridController(), model_error=HEAVY, duration=DURATION)
    assert P(py.arm) == PAPER and P(py.simulated_arm) == HEAVY and py.model_error == {"m2": 1.1}
    assert by_value == by_factor
    assert by_value["final_error"] == list(py.summary.final_error) == list(whole.summary.final_error)
    assert by_value["switched"] is py.summary.switched is False  # (26) never reaches (13) with this model error
    assert by_value["params"] == PAPER.as_dict() and by_value["simulated_params"] == HEAVY.as_dict()
    assert by_value["model_error"] == {"m2": 1.1}
    # relative to the arm of --param: the controller designed for m2 = 2, the simulated m2 = 2.2
    both = cli_json(capsys, "--param", "m2=2", "--model-error", "m2=x1.1")
    assert both["params"]["m2"] == 2.0 and both["model_error"] == {"m2": pytest.approx(2.2)}


def test_text_output_names_the_controllers_arm_and_the_model_error(capsys):
    rc, out, _ = run_cli(capsys, "simulate", "--duration", "0.1", "--model-error", "J2=x0.9")
    assert rc == 0
    assert re.search(r"params: m1=1 m2=1 .* J2=0\.33 g=9\.8 \(the arm the controller is designed for\)", out)
    assert re.search(r"model error: J2=0\.297 \(in the simulated arm\)", out)
    rc, out, _ = run_cli(capsys, "simulate", "--duration", "0.1", "--param", "J2=0.3")
    assert rc == 0 and "J2=0.3 g=9.8 (the arm" in out and "model error: none" in out


def test_a_mismatch_has_to_be_asked_for_by_name():
    """simulate() defaults to the controller's arm (also through a wrapper); an arm that differs from it is
    refused instead of simulating another arm silently; controllers that carry no arm simulate the arm given."""
    with pytest.raises(ParameterError, match="model_error"):
        simulate(HybridController(), HEAVY, duration=0.01)
    assert P(simulate(HybridController(params=HEAVY), arm=HEAVY, duration=0.01).simulated_arm) == HEAVY
    wrapped = simulate(Disturbed(HybridController(params=HEAVY)), duration=0.01, compiled=False)
    assert P(wrapped.arm) == HEAVY == P(wrapped.simulated_arm)

    class Zero:
        phases = ("zero",)

        def reset(self):
            pass

        def __call__(self, t, z):
            return 0.0, 0

    r = simulate(Zero(), HEAVY, duration=0.01)
    assert P(r.arm) == HEAVY == P(r.simulated_arm)
    assert P(simulate(Zero(), duration=0.01).simulated_arm) == PAPER


@pytest.mark.parametrize("model_error, match", [
    ({"mass": 1.0}, "model error: unknown parameter"),
    ({"l2": 3.0}, "model error: l2 .* must lie on the link"),
    ("m2=1.1", "model_error must be a mapping"),
])
def test_bad_model_errors_are_refused_in_python(model_error, match):
    with pytest.raises(ParameterError, match=match):
        simulate(HybridController(), model_error=model_error, duration=0.01)


@pytest.mark.parametrize("args, words", [
    (("--param", "mass=1"), ["unknown parameter", "mass", "allowed"]),
    (("--model-error", "mass=1"), ["--model-error", "unknown parameter", "'mass'", "allowed"]),
    (("--model-error", "mass=x1.1"), ["--model-error", "unknown parameter", "'mass'"]),
    (("--model-error", "m2"), ["NAME=VALUE or NAME=xFACTOR"]),
    (("--model-error", "m2=y1.1"), ["not a number", "y1.1"]),
    (("--model-error", "m2=x-1"), ["model error", "m2", "> 0"]),
    (("--model-error", "l2=3"), ["model error", "l2", "on the link"]),
])
def test_bad_names_and_values_are_refused_with_one_line(capsys, tmp_path, args, words):
    save = tmp_path / "run.csv"
    rc, out, err = run_cli(capsys, "simulate", "--duration", "0.1", "--save", str(save), *args)
    assert rc == 2 and out == "" and not save.exists()
    assert len(err.strip().splitlines()) == 1 and err.startswith("acrobot-mj simulate")
    for word in words:
        assert word in err


def test_render_takes_the_same_flags(capsys, tmp_path):
    """render: a bad --model-error is refused before any file exists; a good one is reported."""
    from conftest import GL_BACKEND

    out = tmp_path / "v.mp4"
    rc, _, err = run_cli(capsys, "render", "--out", str(out), "--model-error", "mass=1")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "'mass'" in err and not out.exists()
    if GL_BACKEND is None:
        pytest.skip("no offscreen OpenGL backend")
    rc, text, err = run_cli(capsys, "render", "--out", str(out), "--duration", "0.2", "--width", "64", "--height",
                            "48", "--model-error", "m2=x1.1")
    assert rc == 0, err
    assert out.exists() and "model error: m2=1.1 (in the simulated arm)" in text


def test_the_robustness_model_category_is_a_model_error():
    """Its runs keep the controller designed for (21) and simulate the varied arm; the other categories simulate
    the controller's arm; the category is labelled with the same term."""
    assert CATEGORIES["model"].label == "model error"
    case = next(c for c in cases("model", n_levels=3) if c.variable == "m2" and c.value == 1.25)
    r = disturbed_run(HybridController(), case, duration=0.1)
    assert P(r.arm) == PAPER and P(r.simulated_arm) == model_variation("m2", 1.25)[0]
    assert r.model_error and r.model_error["m2"] == pytest.approx(1.25)
    delay = cases("delay", n_levels=2)[1]
    assert disturbed_run(HybridController(), delay, duration=0.1).model_error == {}


def test_readme_python_example_shows_what_its_comments_say(tmp_path, capsys, monkeypatch):
    """docs/cli.md's 'From Python' example: the arm run switches at 4.13 s (as --param m2=1.1), the model error
    run never switches and reports {'m2': 1.1}."""
    readme = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", readme, re.S) if "model_error=" in b)
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "docs/cli.md", "exec"), {})
    lines = capsys.readouterr().out.strip().splitlines()
    assert re.match(r"Summary\(switched=True, switch_time=4\.13\d*", lines[0])
    assert lines[1] == "False {'m2': 1.1}"
    assert lines[2] == "1.1 acrobot_mj.controllers.paper.HybridController 9.0"  # the saved log's metadata
    assert (tmp_path / "run.npz").exists()
