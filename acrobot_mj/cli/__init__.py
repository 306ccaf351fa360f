"""The ``acrobot-mj`` command line: the only code of the package that knows argparse.

Each command is two modules. Its parser, ``acrobot_mj.cli.<name>`` (:data:`COMMANDS`), has ``register(subparsers)``,
which adds the parser and names its handler module with ``set_defaults(handler="<name>")``; a parser imports no
mujoco (only light modules of the library: defaults, choices, help numbers), so ``--help`` and ``--version`` work
whatever MUJOCO_GL holds. Its handler, ``acrobot_mj.cli.run.<name>``, has ``run(args) -> int``, which parses
nothing itself, calls the library and prints, and, for a command that writes files into a folder,
``outputs(args)`` (those paths, checked before the work); it imports the library at its top. :func:`main` imports
the handler module by name, once the command is parsed and MUJOCO_GL is settled (a render command's OpenGL backend
chosen): mujoco reads MUJOCO_GL once, at its import. What the parsers share is in :mod:`acrobot_mj.cli._common`,
what the handlers share in :mod:`acrobot_mj.cli.run`. Errors of the package (bad input, a diverged run, a missing
renderer) are printed as one line on stderr with exit status 2; so are usage errors; an error a user's controller
raised is followed by the traceback frames of the user's own code. With ``--json``, standard output carries the
JSON alone: whatever else a command, a controller or a child process writes there goes to standard error.
"""

from __future__ import annotations

from acrobot_mj.cli._common import (PROG, Parser, Terminated, check_outputs, json_alone, named_stdout, report_failure,
                                    signals_interrupt)

import argparse
import importlib
import signal
import sys

from acrobot_mj.errors import AcrobotError
from acrobot_mj import __version__
from acrobot_mj.viz.gl import check_variable, ensure_backend

#: the commands, in the order ``--help`` lists them: each is the module ``acrobot_mj.cli.<name>``
COMMANDS: tuple[str, ...] = ("check", "gains", "arms", "simulate", "reproduce", "render", "view", "search",
                             "compare", "robustness", "score", "bench", "claim3", "plan")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog=PROG, description="The vertical Acrobot in MuJoCo with the trajectory-planning swing-up of"
                     " 'A Simple Control Strategy Based on Trajectory Planning for Vertical Acrobot'.")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for name in COMMANDS:
        importlib.import_module(f"acrobot_mj.cli.{name}").register(sub)
    return parser


#: commands that render offscreen; for them the OpenGL backend is chosen before the parser is built (mujoco
#: reads MUJOCO_GL once, at import). Building the parser imports no mujoco, so --help and --version work
#: whatever MUJOCO_GL holds; every other command checks the variable before its handler is imported.
_GL_COMMANDS = ("render", "reproduce", "compare", "bench", "claim3")


def handler_of(args):
    """``(run, outputs)`` of the parsed command: from its handler module ``acrobot_mj.cli.run.<handler>``, imported
    here and only here, after MUJOCO_GL is settled, because importing it loads mujoco; ``outputs`` is None for a
    command that declares no files. A parser that sets ``func`` (and ``outputs``) instead names the functions themselves."""
    if hasattr(args, "func"):
        return args.func, getattr(args, "outputs", None)
    module = importlib.import_module(f"acrobot_mj.cli.run.{args.handler}")
    return module.run, getattr(module, "outputs", None)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    if sys.stdout is None:  # started with stdout closed (`>&-`): whatever is printed would be lost
        print(f"{PROG}: error: standard output is closed; redirect it to a file or /dev/null", file=sys.stderr)
        return 2
    renders = command in _GL_COMMANDS and not {"-h", "--help", "--no-video", "--replot"} & set(argv)
    if renders:
        try:
            ensure_backend()
        except AcrobotError as exc:
            return report_failure(command, str(exc))
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    received: list[int] = []
    try:
        with signals_interrupt() as received, named_stdout():
            check_variable()
            run, outputs = handler_of(args)
            check_outputs(args, outputs)
            with json_alone(getattr(args, "json", False)):
                status = int(run(args) or 0)
            sys.stdout.flush()  # a full disk or a closed pipe is reported here, not lost at exit
        return status
    except BaseException as exc:
        return _failure(args.command, exc, received)


def _failure(command: str, exc: BaseException, received=()) -> int:
    """The exit status of ``command`` stopped by ``exc`` (printed as one line), called in its ``except`` block: a
    signal (Ctrl-C, SIGTERM, SIGHUP) wins over an error raised while the command cleaned up after it, and over an
    exception that replaced the signal's (``received``: the signals that came, from :func:`signals_interrupt`); an
    exception that is none of the package's, of the system's or a signal is raised again (a bug: its traceback)."""
    interrupt = exc
    while interrupt is not None and not isinstance(interrupt, KeyboardInterrupt):
        interrupt = interrupt.__context__
    if interrupt is None and received:  # e.g. ctypes.ArgumentError("argument 1: Terminated: SIGHUP")
        interrupt = Terminated(received[0])
    if interrupt is not None:  # Ctrl-C, or SIGTERM / SIGHUP (Terminated)
        signum = getattr(interrupt, "signum", signal.SIGINT)
        what = "interrupted" if signum == signal.SIGINT else f"terminated by {signal.Signals(signum).name}"
        if getattr(interrupt, "total", None):  # a parallel map (acrobot_mj.studies.parallel) says how far it got
            what += (f" after {len(interrupt.partial)} of {interrupt.total} tasks had finished (their results are"
                     " not written)")
        print(f"{PROG} {command}: {what}", file=sys.stderr)
        return 128 + signum
    if isinstance(exc, AcrobotError):
        return report_failure(command, str(exc), getattr(exc, "context", ""))
    if isinstance(exc, OSError):
        if isinstance(exc, BrokenPipeError):  # e.g. `acrobot-mj gains --json | head -3`
            import os

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
        if exc.filename == "standard output":
            return report_failure(command, f"cannot write standard output: {exc.strerror or exc}")
        where = f" {exc.filename!r}" if exc.filename else ""
        return report_failure(command, f"cannot write or read{where}: {exc.strerror or exc}")
    if isinstance(exc, MemoryError):
        return report_failure(command, "not enough memory for this size; ask for a smaller run")
    raise exc


