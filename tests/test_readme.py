"""Every command and code example of README.md and of the docs pages runs, literally, and writes what it promises.

The pages (README.md and docs/*.md, :data:`PAGES`) are parsed when the tests are collected: every line of a
```bash block is one command, every ```python block one script, so an edited page is covered as it stands. No
command is listed here; ```text blocks are not run. A command shown on several pages runs once.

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

Each distinct command runs once per session (conftest's ``readme_runs``); a test elsewhere that checks the same
command reads that run. The command that ``scripts/run.sh`` execs after the set-up is, when the README shows it as
well, checked on the run of ``bash scripts/run.sh``: it is the same command line, run in the same folder.
"""

from __future__ import annotations

import ast
import json
import re
import shlex
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
#: the pages whose commands and examples run: the front page and the docs pages (not docs/research/)
PAGES = (README, *sorted((REPO / "docs").glob("*.md")))

#: file names a command or example may promise (by their extension)
OUTPUT_SUFFIXES = (".mp4", ".png", ".csv", ".npz", ".json", ".md", ".txt", ".svg", ".pdf")
#: command-line options whose value is a file / a folder the command writes
FILE_OPTIONS, FOLDER_OPTIONS = ("--out", "--save"), ("--out-dir", "--stills")
#: a command that runs this test suite (not re-run from inside it)
THE_SUITE = "scripts/test.sh"
#: words of a command that runs a study or writes a video (tens of seconds): it is marked slow, so that a parallel
#: run starts it early and the short tests fill the end (conftest.py)
LONG_RUNNING = ("scripts/run.sh", "reproduce", "render", "search", "compare", "robustness", "bench", "claim3", "view")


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


def page_name(path: Path) -> str:
    """A page's path relative to the repository root (``README.md``, ``docs/search.md``)."""
    return path.relative_to(REPO).as_posix()


def marked_block(path: Path, name: str) -> str:
    """The text between ``<!-- NAME:start -->`` and ``<!-- NAME:end -->`` of a page (a generated or checked
    table); fails naming the page when the markers are missing."""
    text = Path(path).read_text()
    start, end = f"<!-- {name}:start -->\n", f"<!-- {name}:end -->"
    assert text.count(start) == 1 and text.count(end) == 1, f"{page_name(Path(path))}: no single {name!r} block"
    return text.split(start, 1)[1].split(end, 1)[0]


def marked_names(text: str) -> list[str]:
    """The names of the marked blocks of a page, in order."""
    return re.findall(r"^<!-- ([\w-]+):start -->$", text, re.M)


def markdown_tables(text: str) -> list[tuple[list[str], list[list[str]]]]:
    """The pipe tables of a Markdown text: (header cells, rows of cells), cells stripped."""
    tables, lines = [], text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("|") and (i == 0 or not lines[i - 1].startswith("|")) and i + 1 < len(lines) \
                and re.fullmatch(r"\|(\s*:?-+:?\s*\|)+", lines[i + 1].strip()):
            rows = []
            for row in lines[i + 2:]:
                if not row.startswith("|"):
                    break
                rows.append(_cells(row))
            tables.append((_cells(line), rows))
    return tables


def _cells(row: str) -> list[str]:
    return [c.strip() for c in re.split(r"(?<!\\)\|", row.strip())[1:-1]]


def rows_not_in(short: str, full: str) -> list[str]:
    """The rows of the tables of ``short`` that are not a row of a table of ``full`` restricted to the short
    table's columns (same header names); [] when every short row is one (a headline table made of the full
    table's rows)."""
    missing = []
    for header, rows in markdown_tables(short):
        sources = [(h, r) for h, r in markdown_tables(full) if set(header) <= set(h)]
        projected = [[row[h.index(c)] for c in header] for h, r in sources for row in r]
        missing += [" | ".join(row) for row in rows if row not in projected] or ([] if rows else ["(no rows)"])
        if not sources:
            missing.append(f"no table with the columns {header}")
    return missing


def page_commands() -> list[tuple[str, str]]:
    """(``PAGE:LINE``, command) of every command of every page, in page order."""
    return [(f"{page_name(p)}:{n}", c) for p in PAGES for n, c in readme_commands(p.read_text())]


def page_examples() -> list[tuple[str, str]]:
    """(``PAGE:LINE``, code) of every Python example of every page."""
    return [(f"{page_name(p)}:{n}", c) for p in PAGES for n, c in readme_examples(p.read_text())]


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


_TEXT = README.read_text()
_COMMANDS = page_commands()
_EXAMPLES = page_examples()


def _command_params(commands):
    """One test per distinct command (a command shown twice runs once), named by its pages and lines."""
    lines: dict[str, list] = {}
    for n, c in commands:
        lines.setdefault(c.partition(" #")[0].strip(), [c]).append(n)
    params = []
    for code, (command, *ns) in lines.items():
        marks = [pytest.mark.skip(reason="this is the test suite itself")] if THE_SUITE in code else []
        if set(LONG_RUNNING) & set(shlex.split(code)):
            marks.append(pytest.mark.slow)
        marks.append(pytest.mark.xdist_group(run_group(command)))  # defined below
        params.append(pytest.param(command, marks=marks, id=f"{'+'.join(ns)}:{code[:80]}"))
    return params


# the README's set-up installs the OpenGL libraries, and several commands render: all run with the offscreen
# backend chosen by conftest.py (MUJOCO_GL is inherited); without one they fail, as tests/test_render.py does
pytestmark = [pytest.mark.render, pytest.mark.usefixtures("gl_backend")]


def run_sh_command() -> str | None:
    """The command line ``scripts/run.sh`` ends in (``exec COMMAND "$@"``, from the repository root), if it does."""
    m = re.search(r'^exec (.+?) "\$@"\s*$', (REPO / "scripts" / "run.sh").read_text(), re.M)
    return m.group(1).strip() if m else None


def _shown_by(command) -> str:
    """The README command whose run shows what ``command`` does: itself, or, for the command that the README's
    ``bash scripts/run.sh`` execs as it stands (after the set-up, which has nothing to do), ``bash scripts/run.sh``:
    the same command line, run literally in the same folder, with the same standard output."""
    code = command.partition(" #")[0].strip()
    run_sh = [c for _, c in _COMMANDS if c.partition(" #")[0].strip() == "bash scripts/run.sh"]
    return run_sh[0] if run_sh and code == run_sh_command() else command


def run_group(command) -> str:
    """``readme-PAGE-lineN``, the page and line of the command that is run to show ``command`` (its first
    showing): the pytest-xdist group of every test that reads that run, so that it is made once, on one worker
    (conftest.ReadmeRuns)."""
    key = _shown_by(command).partition(" #")[0].strip()
    where = next(w for w, c in _COMMANDS if c.partition(" #")[0].strip() == key)
    page, _, line = where.rpartition(":")
    return f"readme-{page.replace('/', '-')}-line{line}"


def shown_command(predicate) -> str | None:
    """The first command of the pages whose words (comment left off) satisfy ``predicate``, or None."""
    return next((c for _, c in _COMMANDS if predicate(shlex.split(c.partition(" #")[0]))), None)


def _run_of(command, readme_runs):
    """(run, folder) that shows what ``command`` does (:func:`_shown_by`)."""
    return readme_runs(_shown_by(command))


def opens_a_window(command: str) -> bool:
    """Whether a command opens MuJoCo's viewer (it then runs on conftest's virtual display, ``display_env``)."""
    return bool(re.search(r"acrobot-mj\s+view\b", command))


@pytest.mark.parametrize("command", _command_params(_COMMANDS))
def test_readme_command(command, readme_runs, request):
    if opens_a_window(command):
        readme_runs(command, request.getfixturevalue("display_env"))
    run, work = _run_of(command, readme_runs)  # run once per session, in its own fresh copy (conftest.ReadmeRuns)
    last = run.stderr.strip().splitlines()[-3:]
    assert run.returncode == 0, f"exit {run.returncode}: {' | '.join(last)}"
    files, folders = promised_paths(command)
    problems = [_exists(work, f, folder=False) for f in files + paths_in_output(run.stdout)]
    problems += [_exists(work, f, folder=True) for f in folders]
    assert not [p for p in problems if p], problems


@pytest.mark.parametrize("code", [pytest.param(c, id=w, marks=[pytest.mark.slow] if "render" in c else [])
                                  for w, c in _EXAMPLES])
def test_readme_python_example(code, checkout_copy, readme_runs, tmp_path):
    script = tmp_path / "example.py"  # outside the copy: the script's folder goes first on sys.path
    script.write_text(code)
    run = readme_runs.timed([str(checkout_copy / ".venv" / "bin" / "python"), str(script)], checkout_copy,
                            f"python example {code.splitlines()[0][:60]}")
    last = run.stderr.strip().splitlines()[-3:]
    assert run.returncode == 0, f"exit {run.returncode}: {' | '.join(last)}"
    problems = [_exists(checkout_copy, f, folder=False) for f in files_named_in(code)]
    assert not [p for p in problems if p], problems


@pytest.mark.parametrize("page", PAGES, ids=page_name)
def test_readme_has_commands_and_examples(page):
    """The parser finds every page's blocks (a broken parser must not pass by finding nothing)."""
    text, name = page.read_text(), page_name(page)
    fences = len(re.findall(r"^\s*```\s*bash\s*$", text, re.M)), len(re.findall(r"^\s*```\s*python\s*$", text, re.M))
    if page == README:
        assert fences[0] >= 1
    commands = [w for w, _ in _COMMANDS if w.startswith(name + ":")]
    assert len(commands) >= fences[0] and len([w for w, _ in _EXAMPLES if w.startswith(name + ":")]) == fences[1]


def test_every_docs_page_is_linked_from_the_readme():
    linked = set(re.findall(r"\]\((docs/[\w.-]+\.md)\)", _TEXT))
    assert {page_name(p) for p in PAGES[1:]} <= linked, "README.md links every docs page"


@pytest.mark.parametrize("page", PAGES, ids=page_name)
def test_the_relative_links_of_a_page_exist(page):
    """Every relative link and image of a page names a file of the checkout (anchors and URLs left aside)."""
    targets = re.findall(r"\]\(([^)\s]+)\)", page.read_text())
    missing = [t for t in targets if not re.match(r"[a-z]+:", t) and not t.startswith("#")
               and not (page.parent / t.split("#")[0]).exists()]
    assert missing == []


@pytest.mark.parametrize("name", marked_names(_TEXT))
def test_a_readme_headline_table_is_made_of_rows_of_its_docs_table(name):
    """Each marked table of README.md is a headline: its rows are rows of the table of the same name on a docs page
    (the table the tests check against its command's output), restricted to the headline's columns; a row whose
    first cell that table lacks is a row of another table of the same page (scripts/update_readme.py writes both)."""
    full = [p for p in PAGES[1:] if name in marked_names(p.read_text())]
    assert len(full) == 1, f"README block {name!r}: one docs page must hold the full table, found {full}"
    named, page = marked_block(full[0], name), full[0].read_text()
    keys = {row[0] for _, rows in markdown_tables(named) for row in rows}
    head, *rows = [line for line in marked_block(README, name).splitlines() if line.startswith("|")]
    own = [r for r in rows[1:] if _cells(r)[0] in keys]
    beside = [r for r in rows[1:] if _cells(r)[0] not in keys]
    assert own, f"README block {name!r}: no row of the docs table of the same name"
    assert rows_not_in("\n".join([head, rows[0], *own]), named) == []
    if beside:
        assert rows_not_in("\n".join([head, rows[0], *beside]), page) == []


def test_rows_not_in_finds_a_row_that_is_not_there():
    full = "| a | b | c |\n|---|---|---|\n| x | 1 | 2 |\n| y | 3 | 4 |\n"
    assert rows_not_in("| a | c |\n|---|---|\n| y | 4 |\n", full) == []
    assert rows_not_in("| a | c |\n|---|---|\n| y | 3 |\n", full) == ["y | 3"]
    assert rows_not_in("| a | d |\n|---|---|\n| y | 4 |\n", full) == ["y | 4", "no table with the columns ['a', 'd']"]
    assert rows_not_in("| a |\n|---|\n", full) == ["(no rows)"]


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


def test_run_sh_is_the_set_up_then_one_command():
    """scripts/run.sh does nothing but the set-up and then exec one command line (`acrobot-mj reproduce ...`): a
    README command of that text is checked on the run of `bash scripts/run.sh` (test_readme_command)."""
    assert run_sh_command() is not None
    text = (REPO / "scripts" / "run.sh").read_text()
    assert [line for line in text.splitlines() if line and not line.startswith("#")] == [
        "set -euo pipefail", 'cd "$(dirname "$0")/.."', "bash scripts/setup.sh", f'exec {run_sh_command()} "$@"']
