"""Every command and code example of README.md runs, literally, and writes what it promises.

The README is parsed when the tests are collected: every line of a ```bash block is one command, every
```python block one script, so an edited README is covered as it stands. No command is listed here.

Where they run: in a fresh temporary copy of this checkout (scripts, docs, models, pyproject.toml; not the
package sources, not .git, .venv or results), with ``.venv`` a symlink to this checkout's ``.venv``. The README's
commands are written for the repository root (``.venv/bin/acrobot-mj ...``, ``bash scripts/run.sh``), so they run
there unchanged, while what they write (``results/``, ``swingup.mp4``, ...) lands in the copy, not in the
checkout. They import the package installed in ``.venv`` (an editable install of this checkout); the copy holds
no ``acrobot_mj`` folder that could shadow it.

What is checked: exit status 0, and that the files a command promises exist and are not empty: the targets of
``--out``/``--save`` (files) and ``--out-dir``/``--stills`` (folders), the ``-> PATH`` of the command's comment,
every ``wrote PATH`` line it prints, every path named in its JSON output, and for a Python example every file
name among its string literals. ``bash scripts/test.sh`` is not run: it is this test suite.
"""

from __future__ import annotations

import ast
import json
import os
import re
import shlex
import shutil
import subprocess
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
VENV = REPO / ".venv"

#: file names a command or example may promise (by their extension)
OUTPUT_SUFFIXES = (".mp4", ".png", ".csv", ".npz", ".json", ".md", ".txt", ".svg", ".pdf")
#: command-line options whose value is a file / a folder the command writes
FILE_OPTIONS, FOLDER_OPTIONS = ("--out", "--save"), ("--out-dir", "--stills")
#: copied into nothing: the checkout's own environment, outputs, caches and the package (the installed one runs)
NOT_COPIED = (".git", ".venv", "results", "out", "build", "dist", ".pytest_cache", "__pycache__", "*.egg-info",
              "acrobot_mj", "*.part", "MUJOCO_LOG.TXT")
#: a command that runs this test suite (not re-run from inside it)
THE_SUITE = "scripts/test.sh"
TIMEOUT = 1800  # [s] per command: a hang fails instead of blocking the suite


def readme_blocks(text: str) -> list[tuple[str, int, str]]:
    """The fenced code blocks of a Markdown text: (language, first line number of the code, code)."""
    blocks, lang, start, body = [], None, 0, []
    for number, line in enumerate(text.splitlines(), 1):
        fence = re.match(r"^\s*(```+|~~~+)\s*([\w+-]*)", line)
        if lang is None and fence:
            lang, start, body, marker = fence.group(2).lower(), number + 1, [], fence.group(1)
        elif lang is not None and line.strip().startswith(marker[:3]) and not line.strip()[3:].strip("`~"):
            blocks.append((lang, start, "\n".join(body)))
            lang = None
        elif lang is not None:
            body.append(line)
    return blocks


def readme_commands(text: str) -> list[tuple[int, str]]:
    """(line number, command) of every command of the ```bash blocks; backslash continuations joined."""
    out = []
    for lang, start, code in readme_blocks(text):
        if lang not in ("bash", "sh", "shell"):
            continue
        pending, first = "", 0
        for offset, line in enumerate(code.splitlines()):
            if not pending:
                first = start + offset
            if line.rstrip().endswith("\\"):
                pending += line.rstrip()[:-1] + " "
                continue
            command = (pending + line).strip()
            pending = ""
            if command and not command.startswith("#"):
                out.append((first, command))
    return out


def readme_examples(text: str) -> list[tuple[int, str]]:
    """(line number, code) of every ```python block."""
    return [(start, code) for lang, start, code in readme_blocks(text) if lang in ("python", "py", "python3")]


def promised_paths(command: str) -> tuple[list[str], list[str]]:
    """(files, folders) a command line names as its outputs: option values and the comment's ``-> PATH``."""
    code, _, comment = command.partition(" #")
    words = shlex.split(code)
    files, folders = [], []
    for option, value in zip(words, words[1:]):
        if option in FILE_OPTIONS:
            files.append(value)
        elif option in FOLDER_OPTIONS:
            folders.append(value)
    for target in re.findall(r"->\s*(\S+)", comment):
        (folders if target.endswith("/") else files).append(target)
    return files, folders


def paths_in_output(stdout: str) -> list[str]:
    """Paths a command reports: ``wrote PATH`` lines and path strings anywhere in its JSON output."""
    found = [m.group(1) for m in re.finditer(r"^wrote (\S+)", stdout, re.M)]
    try:
        doc = json.loads(stdout)
    except ValueError:
        return found

    def walk(v):
        if isinstance(v, dict):
            for x in v.values():
                walk(x)
        elif isinstance(v, list):
            for x in v:
                walk(x)
        elif isinstance(v, str) and v.endswith(OUTPUT_SUFFIXES) and " " not in v:
            found.append(v)

    walk(doc)
    return found


def files_named_in(code: str) -> list[str]:
    """String literals of a Python example that are file names with an output suffix (what it writes)."""
    return [n.value for n in ast.walk(ast.parse(code)) if isinstance(n, ast.Constant) and isinstance(n.value, str)
            and re.fullmatch(r"[\w./-]+", n.value) and n.value.endswith(OUTPUT_SUFFIXES)]


def _exists(cwd: Path, name: str, *, folder: bool) -> str | None:
    """None if ``name`` (relative to cwd) exists and is not empty, else what is wrong."""
    p = cwd / name
    if folder:
        return None if p.is_dir() and any(p.iterdir()) else f"folder {name!r} missing or empty"
    return None if p.is_file() and p.stat().st_size > 0 else f"file {name!r} missing or empty"


@pytest.fixture
def checkout_copy(tmp_path):
    """A fresh copy of the checkout (see the module docstring) with .venv linked; returns its path."""
    if not (VENV / "bin" / "python").exists():
        pytest.fail(f"no {VENV}/bin/python: run `bash scripts/setup.sh` first")
    work = tmp_path / "acrobot-mj"
    shutil.copytree(REPO, work, ignore=shutil.ignore_patterns(*NOT_COPIED), symlinks=True)
    (work / ".venv").symlink_to(VENV, target_is_directory=True)
    # scripts/setup.sh re-installs when its stamp is missing or older than pyproject.toml; the copy must never
    # install itself into the shared .venv (the copy is deleted after the test)
    stamp = VENV / ".acrobot-mj-installed"
    if not stamp.exists():
        pytest.fail(f"{VENV} was not made by scripts/setup.sh (no {stamp.name}): run `bash scripts/setup.sh`")
    t = stamp.stat().st_mtime_ns
    if (work / "pyproject.toml").stat().st_mtime_ns >= t:
        os.utime(work / "pyproject.toml", ns=(t - 10**9, t - 10**9))
    return work


def _run(argv, cwd, timing_name):
    t0 = time.perf_counter()
    try:
        run = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{timing_name}: no result within {TIMEOUT} s")
    seconds = time.perf_counter() - t0
    print(f"README {timing_name}: {seconds:.1f} s")  # shown with pytest -s / -rP: the cost of each command
    return run


_TEXT = README.read_text()
_COMMANDS = readme_commands(_TEXT)
_EXAMPLES = readme_examples(_TEXT)


def _command_params(commands):
    """One test per distinct command (a command shown twice runs once), named by its README lines."""
    lines: dict[str, list] = {}
    for n, c in commands:
        lines.setdefault(c.partition(" #")[0].strip(), [c]).append(n)
    params = []
    for code, (command, *ns) in lines.items():
        marks = [pytest.mark.skip(reason="this is the test suite itself")] if THE_SUITE in code else []
        params.append(pytest.param(command, marks=marks, id=f"line{'+'.join(map(str, ns))}:{code[:80]}"))
    return params


# the README's set-up installs the OpenGL libraries, and several commands render: all run with the offscreen
# backend chosen by conftest.py (MUJOCO_GL is inherited); without one they fail, as tests/test_render.py does
pytestmark = [pytest.mark.render, pytest.mark.usefixtures("gl_backend")]


@pytest.mark.parametrize("command", _command_params(_COMMANDS))
def test_readme_command(command, checkout_copy):
    run = _run(["bash", "-c", command], checkout_copy, command.partition(" #")[0].strip())
    last = run.stderr.strip().splitlines()[-3:]
    assert run.returncode == 0, f"exit {run.returncode}: {' | '.join(last)}"
    files, folders = promised_paths(command)
    problems = [_exists(checkout_copy, f, folder=False) for f in files + paths_in_output(run.stdout)]
    problems += [_exists(checkout_copy, f, folder=True) for f in folders]
    assert not [p for p in problems if p], problems


@pytest.mark.parametrize("code", [pytest.param(c, id=f"line{n}") for n, c in _EXAMPLES])
def test_readme_python_example(code, checkout_copy, tmp_path):
    script = tmp_path / "example.py"  # outside the copy: the script's folder goes first on sys.path
    script.write_text(code)
    run = _run([str(checkout_copy / ".venv" / "bin" / "python"), str(script)], checkout_copy,
               f"python example {code.splitlines()[0][:60]}")
    last = run.stderr.strip().splitlines()[-3:]
    assert run.returncode == 0, f"exit {run.returncode}: {' | '.join(last)}"
    problems = [_exists(checkout_copy, f, folder=False) for f in files_named_in(code)]
    assert not [p for p in problems if p], problems


def test_readme_has_commands_and_examples():
    """The parser finds the README's blocks (a broken parser must not pass by finding nothing)."""
    fences = len(re.findall(r"^\s*```\s*bash\s*$", _TEXT, re.M)), len(re.findall(r"^\s*```\s*python\s*$", _TEXT, re.M))
    assert fences[0] >= 1 and fences[1] >= 1
    assert len({n for n, _ in _COMMANDS}) >= fences[0] and len(_EXAMPLES) == fences[1]


def test_parser_on_a_made_up_readme():
    text = ("intro\n```bash\n.venv/bin/acrobot-mj simulate   # a run\n\n# a comment\n.venv/bin/acrobot-mj render \\\n"
            "  --out a.mp4 --stills s/   # -> a.mp4\n```\ntext\n```python\nx = 'run.npz'\nprint(x)\n```\n"
            "```text\nnot code\n```\n")
    assert readme_commands(text) == [(3, ".venv/bin/acrobot-mj simulate   # a run"),
                                     (6, ".venv/bin/acrobot-mj render    --out a.mp4 --stills s/   # -> a.mp4")]
    assert readme_examples(text) == [(11, "x = 'run.npz'\nprint(x)")]
    assert promised_paths(readme_commands(text)[1][1]) == (["a.mp4", "a.mp4"], ["s/"])
    assert files_named_in(readme_examples(text)[0][1]) == ["run.npz"]
    assert paths_in_output('{"a": {"png": "x/y.png", "n": "4.0.1"}, "b": ["z.csv"]}') == ["x/y.png", "z.csv"]
    assert paths_in_output("wrote results/a.png\nwrote b.csv (3 rows)\n") == ["results/a.png", "b.csv"]
