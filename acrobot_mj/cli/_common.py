"""What every command of the command line shares: the parser class, number and range arguments, the arm's
--param / --model-error flags, JSON output, output checks, signals and the one-line errors."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import signal
import sys
import threading
from acrobot_mj.arm.builtin import ARMS, DEFAULT, arm_from
from acrobot_mj.arm.params import PAPER
from acrobot_mj.controllers.planned import Plan, PlannedController
from acrobot_mj.controllers.trajectory import Trajectory
from acrobot_mj.errors import ParameterError
from acrobot_mj.files import check_writable
from acrobot_mj.studies.spec_names import BUILTIN_SPECS
from acrobot_mj.viz.style import FIGURE_FORMATS


PROG = "acrobot-mj"


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr and exit status 2.

    Arguments such as ``-1+2j``, ``-3e-1`` or ``-inf`` are read as (negative) numbers, not as options, so that
    the value's own check names the flag.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d|\.\d|(inf|infinity|nan)$)", re.IGNORECASE)

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _json_default(x):
    try:
        import numpy as np

        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(f"not JSON serializable: {type(x).__name__}")


#: the JSON texts of the running --json command, written to standard output when it ends (:func:`json_alone`)
_held_json: list[list[str]] = []


def print_json(obj) -> None:
    """Print one JSON object on stdout (NaN/inf are refused: they are not JSON); in a --json command, when the
    command ends (:func:`json_alone`)."""
    text = json.dumps(obj, indent=2, default=_json_default, allow_nan=False)
    if _held_json:
        _held_json[-1].append(text)
    else:
        print(text)


def _flush_c_stdio() -> None:
    """Flush the C library's output buffers (what C code printed is written to its file descriptor now)."""
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C library to load by name (Windows)
        pass


@contextlib.contextmanager
def json_alone(active: bool):
    """For the ``with`` block of a --json command (``active``): whatever is written to standard output -- Python's
    prints, and at file descriptor 1 C code and child processes such as Dask workers, which inherit it -- goes
    to standard error, and the JSON of :func:`print_json` alone is written to standard output at the end (not
    when the block raises)."""
    if not active:
        yield
        return
    real = sys.stdout
    for stream in (real, sys.stderr):
        if stream is not None:
            stream.flush()
    _flush_c_stdio()
    saved = None
    try:
        saved = os.dup(1)
        os.dup2(2, 1)
    except OSError:  # file descriptor 1 or 2 is closed: only Python's prints are redirected
        if saved is not None:
            os.close(saved)
            saved = None
    held: list[str] = []
    _held_json.append(held)
    sys.stdout = sys.stderr if sys.stderr is not None else open(os.devnull, "w")
    try:
        yield
    finally:
        sys.stdout = real
        _held_json.remove(held)
        for stream in (sys.__stdout__, real, sys.stderr):
            if stream is not None:
                try:
                    stream.flush()
                except (OSError, ValueError):
                    pass
        _flush_c_stdio()
        if saved is not None:
            os.dup2(saved, 1)
            os.close(saved)
    for text in held:
        print(text)


def complex_arg(text: str) -> complex:
    try:
        value = complex(text.replace(" ", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r} (use e.g. -3 or -1+2j)") from None
    return value


#: largest seed the commands accept (numpy takes any integer >= 0; 32 bits are plenty and stay portable)
SEED_MAX = 2**32 - 1


def int_in(lo: int, hi: int):
    """An argparse ``type`` for an integer in [lo, hi]; argparse names the flag in front of its message."""

    def parse(text: str) -> int:
        try:
            value = int(text.strip())
        except ValueError:
            value = None
        if value is None or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be an integer from {lo} to {hi}, got {text!r}")
        return value

    parse.__name__ = f"integer from {lo} to {hi}"
    parse.range = (lo, hi)
    return parse


def float_arg(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def _param_assignment(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE (e.g. m2=1.1), got {text!r}")
    return name.strip(), float_arg(value)


def _model_error_assignment(text: str) -> tuple[str, float, bool]:
    """``NAME=VALUE`` or ``NAME=xFACTOR`` -> (name, number, whether it is a factor)."""
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE or NAME=xFACTOR (e.g. m2=1.1 or m2=x1.1), got {text!r}")
    value = value.strip()
    factor = value[:1] in ("x", "X")
    return name.strip(), float_arg(value[1:] if factor else value), factor


_PARAM_NAMES = "m1, m2 [kg], L1, L2, l1, l2 [m], J1, J2 [kg m^2], g [m/s^2]"


def add_param_args(p: argparse.ArgumentParser, *, model_error: bool = False) -> None:
    """--param NAME=VALUE (repeatable): the arm, the one the controller is designed for and the one simulated.

    With ``model_error``, also --model-error NAME=VALUE or NAME=xFACTOR (repeatable): a model error, the simulated
    arm differs from the controller's arm in these parameters.
    """
    add_arm_arg(p)
    role = " the controller is designed for it and it is simulated (see --model-error);" if model_error else ""
    p.add_argument("--param", type=_param_assignment, action="append", default=[], metavar="NAME=VALUE",
                   help=f"change a parameter of the arm (repeatable):{role} {_PARAM_NAMES}; default the paper's"
                   " parameters (21) with J1 = 0.0833, g = 9.8")
    if model_error:
        p.add_argument("--model-error", type=_model_error_assignment, action="append", default=[],
                       metavar="NAME=VALUE|NAME=xFACTOR",
                       help="a model error (repeatable): the simulated arm's NAME is VALUE, or FACTOR times the"
                       " arm's (e.g. m2=x1.1), while the controller stays designed for the arm (--param)")


def add_arm_arg(p: argparse.ArgumentParser) -> None:
    """--arm NAME|FILE.toml: a built-in arm or an arm file (docs/arm-format.md); default the paper's (21)."""
    p.add_argument("--arm", metavar="NAME|FILE.toml", default=None, type=arm_name,
                   help=f"the arm: a built-in one ({', '.join(ARMS)}) or a TOML file (docs/arm-format.md);"
                   " default the paper's arm, its parameters (21)")


def arm_name(text: str) -> str:
    """An argparse ``type`` for --arm: a non-empty name or path (which arm it names is checked when it is read)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name an arm: a built-in one (see `acrobot-mj arms`) or a .toml file,"
                                         f" got {text!r}")
    return text


def arm_from_args(args):
    """The :class:`~acrobot_mj.arm.description.Arm` of --arm (the paper's without it)."""
    return arm_from(getattr(args, "arm", None) or DEFAULT)


def params_from(args, *, rigid: bool = False):
    """The arm selected by --arm and --param as AcrobotParams (validated; a bad name or value raises
    ParameterError). The paper's controllers need a two-link Acrobot: any other --arm is refused by name. An arm
    whose joints have damping or friction or whose motor has a torque limit gives, with ``rigid``, its
    rigid-body model (what the controllers are designed on); without, it is refused (AcrobotParams cannot hold
    those: such an arm runs on its own MJCF, :func:`controller_from_args`)."""
    base = PAPER
    if getattr(args, "arm", None):
        arm = arm_from_args(args)
        try:
            base = arm.to_params(inertial_only=True)
        except ParameterError as exc:
            raise ParameterError(f"--arm {args.arm}: this command runs the paper's two-link Acrobot (passive shoulder,"
                                 f" active elbow) and this arm is not one: {exc}") from None
        if not (arm.lossless or rigid):
            raise ParameterError(lossy_refusal(args))
    return base.replace(**dict(args.param)) if args.param else base


def lossy_refusal(args) -> str:
    """Why --param / --model-error cannot change an arm with damping, friction or a torque limit."""
    return (f"--arm {args.arm}: --param and --model-error change a two-link Acrobot without joint damping, friction"
            " or motor torque limit, and this arm sets one; change its parameters in a TOML file (--arm FILE.toml,"
            " docs/arm-format.md)")


def model_error_from(args, params) -> dict[str, float] | None:
    """The simulated arm's values from --model-error (factors applied to ``params``), or None without the flag."""
    if not getattr(args, "model_error", None):
        return None
    allowed = params.as_dict()
    out = {}
    for name, value, factor in args.model_error:
        if name not in allowed:
            raise ParameterError(f"--model-error: unknown parameter {name!r}; allowed: {list(allowed)}")
        out[name] = value * allowed[name] if factor else value
    return out


def arm_rows(result) -> list[tuple[str, str]]:
    """Two ``(label, value)`` rows: the arm the controller is designed for, and the model error of the simulated arm."""
    arm = " ".join(f"{k}={v:g}" for k, v in result.arm.to_params(inertial_only=True).as_dict().items())
    error = " ".join(f"{k}={v:g}" for k, v in result.model_error.items())
    return [("params", f"{arm} (the arm the controller is designed for)"),
            ("model error", f"{error} (in the simulated arm)" if error else "none (the simulated arm is that arm)")]


def trajectory_from(args):
    return Trajectory(p1=args.p1, p2=args.p2, p3=args.p3)


def add_trajectory_args(p: argparse.ArgumentParser) -> None:
    """--p1 --p2 --p3 with the paper's (26) as defaults (shared by simulate and render)."""
    p.add_argument("--p1", type=float_arg, default=0.5, help="trajectory parameter p1 in (0, 1) (default 0.5, the paper's"
                   " p = (0.5, 9, 5) (26))")
    p.add_argument("--p2", type=float_arg, default=9.0, help="trajectory parameter p2 > 0 [rad/s] (default 9, the paper's"
                   " p = (0.5, 9, 5) (26))")
    p.add_argument("--p3", type=float_arg, default=5.0,
                   help="trajectory parameter p3 > 0 [1/s] (default 5, the paper's p = (0.5, 9, 5) (26); the paper"
                   " asks p3 > 5 but uses 5)")


class _NamedStdout:
    """Standard output whose write errors (a full disk, an I/O error) name it, as file errors name their file."""

    def __init__(self, stream):
        self._stream = stream

    def _call(self, name, *args):
        try:
            return getattr(self._stream, name)(*args)
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, "standard output") from None

    def write(self, text):
        return self._call("write", text)

    def flush(self):
        return self._call("flush")

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextlib.contextmanager
def named_stdout():
    stream = sys.stdout
    sys.stdout = _NamedStdout(stream)
    try:
        yield
    finally:
        sys.stdout = stream


class Terminated(KeyboardInterrupt):
    """Raised in the main thread on SIGTERM or SIGHUP, so that cleanup (``finally``) runs as on Ctrl-C."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextlib.contextmanager
def signals_interrupt():
    """For the ``with`` block: SIGTERM and SIGHUP raise :class:`Terminated` (once) in the main thread; signals
    that were ignored (e.g. SIGHUP under ``nohup``) stay ignored; the previous handlers are restored on exit.

    Yields the list of the SIGTERM / SIGHUP numbers received in the block: a caller can tell that a signal stopped
    the block even where its exception was replaced on the way out (ctypes turns an exception raised while it
    converts a call's arguments into a ``ctypes.ArgumentError`` that keeps only its text). SIGINT keeps Python's
    own handler (asyncio, which Dask's client runs, installs its Ctrl-C handling only over that one)."""
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return

    def handler(signum, frame):
        received.append(signum)
        if len(received) == 1:  # a repeated signal must not interrupt the cleanup of the first
            raise Terminated(signum)

    previous = {}
    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):  # no SIGHUP on Windows
        if sig is not None and signal.getsignal(sig) not in (signal.SIG_IGN, None):
            previous[sig] = signal.signal(sig, handler)
    try:
        yield received
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


#: argparse destinations that name outputs: checked before a command starts its work
_OUTPUT_FILES = ("out", "save")
_OUTPUT_FOLDERS = ("out_dir", "stills")


def check_outputs(args, outputs=None) -> None:
    """Refuse unwritable outputs before the work: the named files and folders and the files a command declares
    with ``outputs`` (``outputs(args)`` -> paths, e.g. the files it writes into its folder); also a file named
    twice, and a file that is also the folder of another output."""
    from pathlib import Path

    for name in _OUTPUT_FOLDERS:
        if getattr(args, name, None):
            check_writable(getattr(args, name), folder=True)
    files = [getattr(args, name) for name in _OUTPUT_FILES if getattr(args, name, None)]
    files += list(outputs(args)) if outputs is not None else []
    for path in files:
        check_writable(path)
    seen: dict = {}
    for path in files:
        key = Path(path).resolve()
        if key in seen:
            raise ParameterError(f"{str(path)!r} would be written twice; give the outputs different names")
        seen[key] = path
    for key, path in seen.items():
        for parent in key.parents:
            if parent in seen:
                raise ParameterError(f"{str(seen[parent])!r} cannot be both a file and the folder of {str(path)!r};"
                                     " give the outputs different names")


def report_failure(command: str, message: str, context: str = "") -> int:
    """Print the one-line error of a command, then ``context`` if any (the traceback frames of a user's code),
    and return the exit status 2."""
    print(f"{PROG} {command}: error: {' '.join(message.split())}", file=sys.stderr)
    if context:
        print(context, file=sys.stderr)
    return 2



def add_plan_arg(p: argparse.ArgumentParser) -> None:
    """--plan FILE.json: one planned trajectory per active joint of --arm (the layout ``search optimize --arm``
    writes); it replaces --p1 --p2 --p3, and runs the paper's method on any arm."""
    p.add_argument("--plan", metavar="FILE.json", default=None,
                   help="a plan for the arm's active joints (JSON: {\"joints\": [{\"joint\", \"p1\", \"p2\", \"p3\","
                   " \"start\", \"end_turns\"}, ...]}, as written by `search optimize --arm`); replaces --p1 --p2"
                   " --p3 and runs the paper's method on any --arm. Needed for arms other than a two-link Acrobot")


def planned_from_args(args):
    """The :class:`~acrobot_mj.controllers.planned.PlannedController` of --arm and --plan, or None when the
    command runs the paper's two-link controller (no --plan, and --arm absent or a two-link Acrobot)."""
    plan_file = getattr(args, "plan", None)
    if plan_file is None:
        if not getattr(args, "arm", None):
            return None
        arm = arm_from_args(args)
        if arm.joints == ("passive", "active"):
            return None
        raise ParameterError(f"--arm {args.arm}: this arm ({arm.n} links, joints {'-'.join(arm.joints)}) needs"
                             " --plan FILE.json, one trajectory per active joint (e.g. a plan_1.json written by"
                             f" `acrobot-mj search optimize --arm {args.arm}`)")
    if getattr(args, "param", None) or getattr(args, "model_error", None):
        raise ParameterError("--param and --model-error change the two-link Acrobot's parameters; with --plan,"
                             " change the arm in its TOML file (--arm FILE.toml)")
    arm = arm_from_args(args)
    return PlannedController(arm, Plan.load(plan_file, arm=arm))


def plan_title(controller) -> str:
    """A one-line description of a plan: ``joint 2: p = (0.5, 9, 5), -1 turn; ...``."""
    return "; ".join(f"joint {j + 1}: p = ({t.p1:.4g}, {t.p2:.4g}, {t.p3:.4g}), {round(t.q2e / 6.283185307179586):+d}"
                     " turn" for j, t in zip(controller.plan.joints, controller.plan.trajectories))


def add_controller_arg(p: argparse.ArgumentParser) -> None:
    """--controller SPEC: any controller of :mod:`acrobot_mj.studies.spec` (a built-in or a user's)."""
    p.add_argument("--controller", metavar="SPEC", default=None,
                   help=f"the controller: a built-in one ({', '.join(BUILTIN_SPECS)}) or your own, MODULE:NAME or"
                   " PATH.py:NAME with optional :KEY=VALUE,... keywords (a class or factory, given arm= when it"
                   " takes it, or a function f(t, z) -> tau); see 'Write your own controller' in docs/controllers.md."
                   " Default: the paper's method with --p1 --p2 --p3 (or --plan)")


def add_initial_state_arg(p: argparse.ArgumentParser) -> None:
    """--initial-state Q1,...,QN,Q1DOT,...,QNDOT: the state at t = 0 (default hanging at rest, (22))."""
    p.add_argument("--initial-state", metavar="Z", default=None, type=_state,
                   help="the state at t = 0: 2n comma-separated numbers q1,...,qn,q1dot,...,qndot [rad, rad/s],"
                   " q = 0 upright (default: hanging at rest, q = (pi, 0, ...), the paper's (22))")


def add_control_period_arg(p: argparse.ArgumentParser) -> None:
    """--control-period SECONDS: a zero-order hold of the controller (default: called at every RK4 stage)."""
    p.add_argument("--control-period", metavar="SECONDS", type=float_arg, default=None,
                   help="the controller's sampling period [s], a whole number of timesteps: it sees the state once"
                   " per period and its torque is held (a motor driver at 1/SECONDS Hz; the double_pendulum"
                   " benchmark holds it over each 2 ms step). Default: the continuous-time law, called at every"
                   " RK4 stage")


def _state(text: str) -> tuple:
    try:
        z = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(x) for x in z):
        raise argparse.ArgumentTypeError(f"must be finite numbers, got {text!r}")
    return z


def initial_state_from(args, size: int):
    """--initial-state as an array of ``size`` values, or the runner's default (None: hanging at rest)."""
    z = getattr(args, "initial_state", None)
    if z is None:
        return None
    if len(z) != size:
        raise ParameterError(f"--initial-state needs {size} numbers for this arm (q1..q{size // 2}, their"
                             f" rates), got {len(z)}")
    return z


def add_scheduler_arg(p: argparse.ArgumentParser) -> None:
    """--scheduler ADDRESS: run the command's tasks on a running Dask scheduler (:mod:`acrobot_mj.studies.parallel`)."""
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the work on the workers of a running Dask scheduler, e.g. tcp://HOST:8786 (started"
                   " with `dask scheduler`, workers with `dask worker tcp://HOST:8786`); replaces --jobs. The"
                   " results are the same as on this machine")


def add_format_arg(p: argparse.ArgumentParser) -> None:
    """--format png|pdf|svg: the file format of the command's figures (:data:`acrobot_mj.viz.style.FIGURE_FORMATS`)."""
    p.add_argument("--format", choices=FIGURE_FORMATS, default=FIGURE_FORMATS[0], dest="fmt",
                   help=f"file format of the figures: {', '.join(FIGURE_FORMATS)} (default {FIGURE_FORMATS[0]};"
                   " pdf and svg are vector graphics)")
