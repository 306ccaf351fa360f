"""The command line's text output (acrobot_mj/cli/_format.py): numbers to their meaningful digits with units, and
progress bars only when standard error is a terminal. --json keeps full precision."""

from __future__ import annotations

import json
import math
import re
import sys

import numpy as np
import pytest

from acrobot_mj.cli import _format as fmt
from acrobot_mj.cli.run.bench import _row


def test_number_keeps_sig_digits_and_no_more(rng):
    for x in np.concatenate([10.0 ** rng.uniform(-12, 12, 300), -(10.0 ** rng.uniform(-12, 12, 300))]):
        for sig in (2, 3, 4, 6):
            text = fmt.number(x, sig)
            back = float(text.replace(",", ""))
            assert abs(back - x) <= 0.5 * 10.0 ** (math.floor(math.log10(abs(x))) - sig + 1) * (1 + 1e-9), (x, sig, text)
            digits = re.sub(r"e.*$", "", text).replace(",", "").replace("-", "").replace(".", "").lstrip("0")
            assert len(digits.rstrip("0")) <= sig, (x, sig, text)  # never more digits than asked for


def test_number_reads_as_a_person_writes():
    assert fmt.number(4.1079999999997066) == "4.108"
    assert fmt.number(282.2194) == "282.2"
    assert fmt.number(169812.3, 3) == "170,000"
    assert fmt.number(3.7e-08, 2) == "3.7e-08"
    assert fmt.number(0.0833) == "0.0833"
    assert (fmt.number(0), fmt.number(None), fmt.number(True), fmt.number(math.inf)) == ("0", "none", "True", "inf")


def test_quantities_vectors_and_states_carry_their_units():
    assert fmt.quantity(4.1079999999997066, "s", resolution=1e-3) == "4.108 s"
    assert fmt.quantity(4.1, "s", resolution=5e-4) == "4.1000 s"
    assert fmt.quantity(None, "s") == "none"
    assert fmt.vector([1.23456, -2e-9], "N m") == "(1.23, -2.00e-09) N m"
    assert fmt.state([0.1, -0.2, 0.0, 3.0]) == "q = (0.1, -0.2) rad, qdot = (0, 3) rad/s"
    assert fmt.fields([("a", "1"), ("long label", "2")]) == "         a: 1\nlong label: 2\n"


def test_progress_bars_only_on_a_terminal(monkeypatch):
    class Stream:
        def __init__(self, tty):
            self.tty = tty

        def isatty(self):
            return self.tty

    class Args:
        json = False

    monkeypatch.setattr(sys, "stderr", Stream(False))
    assert fmt.show_progress(Args()) is False
    monkeypatch.setattr(sys, "stderr", Stream(True))
    assert fmt.show_progress(Args()) is True and fmt.show_progress() is True
    Args.json = True
    assert fmt.show_progress(Args()) is False  # --json: nothing but the JSON


def test_simulate_prints_rounded_values_with_units_and_no_bar_into_a_pipe(main_cli):
    """Standard error is a file here (as in CI logs and pipes): no progress bar. The text is the JSON's numbers
    rounded: the switch time to the 1 ms step, the peak torque to 4 digits."""
    rc, out, err = main_cli("simulate", "--duration", "5")
    assert rc == 0 and err == "", err
    rc, js, _ = main_cli("simulate", "--duration", "5", "--json")
    ref = json.loads(js)
    assert f"switch time: {ref['switch_time']:.3f} s\n" in out
    assert re.search(rf"^ *peak torque: {ref['peak_torque'][0]:.4g} N m$", out, re.M)
    assert re.search(r"^ *balanced: (True|False)$", out, re.M)
    assert re.search(r"^ *final error: q = \(\S+, \S+\) rad, qdot = \(\S+, \S+\) rad/s$", out, re.M)
    assert not re.search(r"\d\.\d{7,}", out), out  # no raw float anywhere


def test_bench_figures_carry_units():
    assert _row("bare_steps_per_s", 169812.3) == ("bare_steps_per_s", "170,000 steps/s")
    assert _row("search_dask_candidates_per_s_2_workers", 598.2) == ("search_dask_candidates_per_s_2_workers",
                                                                     "598 candidates/s")
    assert _row("render_fps", 4.604) == ("render_fps", "4.6 frames/s")
    assert _row("search_speedup", 4.846) == ("search_speedup", "4.85x")
    assert _row("closed_loop_ratio", 0.04279) == ("closed_loop_ratio", "0.0428")
    assert _row("reproduce_s", None) == ("reproduce_s", "not measured (--size below 1)")
    assert _row("search_threads", 2) == ("search_threads", "2")


def test_gains_prints_the_eigenvalues_rounded(main_cli):
    rc, out, _ = main_cli("gains", "--poles", "-1+2j", "-1-2j", "-3", "-4")
    assert rc == 0
    eig = re.search(r"^eig\(A - B K\) = \[(.*)\] 1/s$", out, re.M).group(1).split(", ")
    assert sorted(eig) == sorted(["-1+2j", "-1-2j", "-3", "-4"])


def test_one_motors_torque_is_a_number_and_several_a_vector():
    from acrobot_mj.cli._format import run_summary

    base = {"switched": True, "switch_time": 1.9465, "balanced": True, "final_error": [0.0] * 4}
    one = dict(run_summary({**base, "peak_torque": [6.0], "final_torque": [-1.9e-11]}, timestep=2e-3))
    assert one["peak torque"] == "6 N m" and one["final torque"] == "-1.9e-11 N m"
    two = dict(run_summary({**base, "final_error": [0.0] * 6, "peak_torque": [6.0, 3.5], "final_torque": [0, 0]}))
    assert two["peak torque"] == "(6, 3.5) N m"


# --- the help texts -------------------------------------------------------------------------------------------

#: each equation number of the paper the help texts cite, and the words that must stand beside it (within 80
#: characters) so that a reader without the paper knows what it is
EQUATION_WORDS = {"1": "equations of motion", "9": "trajectory", "13": "switching box", "16": "tracking",
                  "19": "stabilizer", "21": "parameters", "22": "hanging at rest", "23": "p = (0.5, 4, 8)",
                  "26": "p = (0.5, 9, 5)"}


def _help_texts():
    """(command, where, text) of every description and help string of the command line."""
    import argparse

    from acrobot_mj.cli import build_parser

    def walk(parser, path):
        yield path, "description", parser.description or ""
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for choice in action._choices_actions:
                    yield path, f"help of {choice.dest}", choice.help or ""
                for name, sub in action.choices.items():
                    yield from walk(sub, f"{path} {name}")
            else:
                yield path, "/".join(action.option_strings) or action.dest, action.help or ""

    return list(walk(build_parser(), "acrobot-mj"))


def _options():
    import argparse

    from acrobot_mj.cli import build_parser

    found = set()

    def walk(parser):
        for action in parser._actions:
            found.update(action.option_strings)
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    walk(sub)

    walk(build_parser())
    return found


def test_every_equation_number_in_the_help_is_said_in_words():
    import re

    for command, where, text in _help_texts():
        text = " ".join(text.split())
        for m in re.finditer(r"\((\d+)\)", text):
            near = text[max(0, m.start() - 80):m.end() + 80]
            if m.group(1) in ("8", "25") and text[max(0, m.start() - 5):m.start()].endswith(")-"):
                continue  # the end of a range (1)-(8), (19)-(25)
            assert EQUATION_WORDS[m.group(1)] in near, (command, where, near)


def test_the_help_names_only_options_and_docs_that_exist():
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    options = _options()
    for command, where, text in _help_texts():
        text = " ".join(text.split())
        for option in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", text):
            assert option in options, (command, where, option)
        for page in re.findall(r"docs/[\w./-]+\.md", text):
            assert (root / page).is_file(), (command, where, page)
        for section, page in re.findall(r"'([^']+)' in (docs/[\w./-]+\.md)", text):
            assert f"## {section}\n" in (root / page).read_text(), (command, where, section, page)
        assert "the README's" not in text or "README.md" in text, (command, where)


def test_simulate_help_defines_balanced_with_the_runners_tolerance(main_cli):
    from acrobot_mj.sim.runner import BALANCE_TOL

    rc, out, _ = main_cli("simulate", "--help")
    assert rc == 0
    text = " ".join(out.split())
    assert f"'balanced' means every entry of the final error (wrapped angles, rates) is within {BALANCE_TOL:g}" in text


@pytest.mark.parametrize("argv", [["simulate", "--save", "run.csv"], ["reproduce"], ["render", "--out", "v.mp4", "--stills", "s"],
                                  ["compare"], ["compare", "--replot", "c"], ["robustness", "--out-dir", "r"],
                                  ["robustness", "--replot", "r"], ["score", "--table", "t.md"], ["search", "map"],
                                  ["search", "optimize"], ["search", "optimize", "--arm", "four-link-mixed"],
                                  ["search", "verify"], ["claim3"]])
def test_docs_cli_lists_the_files_each_command_writes(argv):
    """Each file a command declares it writes (what the CLI checks before the work) is named in docs/cli.md's
    table, in the row of that command."""
    import re
    from pathlib import Path

    from acrobot_mj.cli import build_parser

    page = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text()
    rows = {}
    for m in re.finditer(r"^\| `([^`]+)`[^|]*\| (.*) \|$", page, re.M):
        words = []
        for w in m.group(1).split():
            if w.startswith(("-", "[")):
                break
            words.append(w)
        rows[" ".join(words)] = m.group(2)
    command = " ".join(argv[:2]) if argv[0] == "search" else argv[0]
    args = build_parser().parse_args(argv)
    given = {Path(a).name for a in argv}
    for name in {Path(f).name for f in getattr(args, "outputs", lambda a: [])(args)} - given:
        generic = name.replace("p1_0.5", "p1_P1").replace("four-link-mixed", "ARM").replace("v_", "FILE_")
        if command == "claim3" and name.endswith(".mp4"):
            generic = "ARM.mp4"
        generic = re.sub(r"plan_\d\.json", "plan_1.json", generic)
        assert any(f"`{n}`" in rows[command] for n in (name, generic, generic.replace(".png", ".FMT"))), (command, name)


@pytest.mark.parametrize("xs", [[96880.0, 140600.0], [1234567.0, -2.5, 1e-5], [0.0, 1000.0]])
def test_a_vector_separates_its_entries_by_commas_and_nothing_else(xs):
    from acrobot_mj.cli._format import number, vector

    text = vector(xs, "N m")
    assert text.endswith(") N m")
    entries = text[1:-len(") N m")].split(", ")
    assert len(entries) == len(xs)
    for got, x in zip(entries, xs):
        assert float(got) == pytest.approx(x, rel=1e-2, abs=1e-12)  # each entry one number, not split at a ","
        assert got == number(x, 3).replace(",", "")
