"""The ``acrobot-mj`` command line: thin wrappers around the library.

Errors of the package (bad input, a diverged run, a missing renderer) are printed as one line on stderr
with exit status 2; so are usage errors. Subcommands live in the modules listed in ``_COMMAND_MODULES``:
each module has ``register(subparsers)`` which adds its parser and sets ``func`` to a handler
``handler(args) -> int``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import re
import signal
import sys
import threading

from .errors import AcrobotError

PROG = "acrobot-mj"


class _Parser(argparse.ArgumentParser):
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


def print_json(obj) -> None:
    """Print one JSON object on stdout (NaN/inf are refused: they are not JSON)."""
    print(json.dumps(obj, indent=2, default=_json_default, allow_nan=False))


def _complex(text: str) -> complex:
    try:
        value = complex(text.replace(" ", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r} (use e.g. -3 or -1+2j)") from None
    return value


#: largest seed the commands accept (numpy takes any integer >= 0; 32 bits are plenty and stay portable)
SEED_MAX = 2**32 - 1


def _int_in(lo: int, hi: int):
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


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def _param_assignment(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE (e.g. m2=1.1), got {text!r}")
    return name.strip(), _float(value)


def _model_error_assignment(text: str) -> tuple[str, float, bool]:
    """``NAME=VALUE`` or ``NAME=xFACTOR`` -> (name, number, whether it is a factor)."""
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE or NAME=xFACTOR (e.g. m2=1.1 or m2=x1.1), got {text!r}")
    value = value.strip()
    factor = value[:1] in ("x", "X")
    return name.strip(), _float(value[1:] if factor else value), factor


_PARAM_NAMES = "m1, m2 [kg], L1, L2, l1, l2 [m], J1, J2 [kg m^2], g [m/s^2]"


def add_param_args(p: argparse.ArgumentParser, *, model_error: bool = False) -> None:
    """--param NAME=VALUE (repeatable): the arm, the one the controller is designed for and the one simulated.

    With ``model_error``, also --model-error NAME=VALUE or NAME=xFACTOR (repeatable): a model error, the simulated
    arm differs from the controller's arm in these parameters.
    """
    role = " the controller is designed for it and it is simulated (see --model-error);" if model_error else ""
    p.add_argument("--param", type=_param_assignment, action="append", default=[], metavar="NAME=VALUE",
                   help=f"change a parameter of the arm (repeatable):{role} {_PARAM_NAMES}; default the paper's"
                   " (21) with J1 = 0.0833, g = 9.8")
    if model_error:
        p.add_argument("--model-error", type=_model_error_assignment, action="append", default=[],
                       metavar="NAME=VALUE|NAME=xFACTOR",
                       help="a model error (repeatable): the simulated arm's NAME is VALUE, or FACTOR times the"
                       " arm's (e.g. m2=x1.1), while the controller stays designed for the arm (--param)")


def params_from(args):
    """The arm selected by --param: an AcrobotParams (validated; a bad name or value raises ParameterError)."""
    from .params import PAPER

    return PAPER.replace(**dict(args.param)) if args.param else PAPER


def model_error_from(args, params) -> dict[str, float] | None:
    """The simulated arm's values from --model-error (factors applied to ``params``), or None without the flag."""
    from .errors import ParameterError

    if not getattr(args, "model_error", None):
        return None
    allowed = params.as_dict()
    out = {}
    for name, value, factor in args.model_error:
        if name not in allowed:
            raise ParameterError(f"--model-error: unknown parameter {name!r}; allowed: {list(allowed)}")
        out[name] = value * allowed[name] if factor else value
    return out


def print_arms(result) -> None:
    """Two text lines: the arm the controller is designed for, and the model error of the simulated arm."""
    arm = " ".join(f"{k}={v:g}" for k, v in result.params.as_dict().items())
    error = " ".join(f"{k}={v:g}" for k, v in result.model_error.items())
    print(f"{'params':>13s}: {arm} (the arm the controller is designed for)")
    print(f"{'model_error':>13s}: " + (f"{error} (in the simulated arm)" if error else "none (the simulated arm is that arm)"))


# --- commands --------------------------------------------------------------------------------------------


def _cmd_check(args) -> int:
    from .check import run_checks

    rep = run_checks(params_from(args), samples=args.samples, seed=args.seed).as_dict()
    rows = [
        ("mass matrix  mj_fullM vs N(q) (3)", "max_mass_matrix_error", 1e-9),
        ("bias force   qfrc_bias vs M + P (4)-(5)", "max_bias_error", 1e-9),
        ("accelerations qacc vs g + h tau (6)-(8)", "max_qacc_error", 1e-9),
        ("energy       data.energy vs analytic", "max_energy_error", 1e-9),
        ("linearization mjd_transitionFD vs (A, B) at the upright", "max_linearization_error", 1e-5),
        ("linearization at random states", "max_linearization_error_random_states", 1e-5),
        (f"energy drift, tau = 0, {rep['energy_duration_s']:g} s of RK4 at 1 ms", "energy_drift", 1e-6),
    ]
    passed = all(rep[key] <= bound for _, key, bound in rows) and not rep["mujoco_warnings"]
    if args.json:
        print_json(rep)
        return 0 if passed else 1
    print(f"MuJoCo {rep['mujoco_version']}: {rep['samples']} random states and torques (seed {rep['seed']})")
    for label, key, bound in rows:
        ok = "ok" if rep[key] <= bound else "FAIL"
        print(f"  {label:<58s} {rep[key]:10.3e}  (bound {bound:g}) {ok}")
    for message in rep["mujoco_warnings"]:
        print(f"  MuJoCo warned: {' '.join(message.split())} FAIL")
    return 0 if passed else 1


def _cmd_gains(args) -> int:
    from .control import closed_loop_eigenvalues, stabilizer_gain
    from .params import PAPER, PAPER_PRINTED

    params = params_from(args)
    if args.printed_params:
        params = PAPER_PRINTED.replace(**dict(args.param))
    K = stabilizer_gain(params, args.poles)
    ev = closed_loop_eigenvalues(params, K)
    out = {
        "K": [float(x) for x in K],
        "poles": [float(p.real) if p.imag == 0 else str(p) for p in args.poles],
        "closed_loop_eigenvalues": [float(e.real) if abs(e.imag) < 1e-9 else str(complex(e)) for e in ev],
        "params": params.as_dict(),
    }
    if args.json:
        print_json(out)
    else:
        print("K =", "[" + ", ".join(f"{x:.4f}" for x in K) + "]")
        print("eig(A - B K) =", out["closed_loop_eigenvalues"])
    return 0


def _trajectory_from(args):
    from .trajectory import Trajectory

    return Trajectory(p1=args.p1, p2=args.p2, p3=args.p3)


def add_trajectory_args(p: argparse.ArgumentParser) -> None:
    """--p1 --p2 --p3 with the paper's (26) as defaults (shared by simulate and render)."""
    p.add_argument("--p1", type=_float, default=0.5, help="trajectory parameter p1 in (0, 1) (default 0.5, (26))")
    p.add_argument("--p2", type=_float, default=9.0, help="trajectory parameter p2 > 0 [rad/s] (default 9, (26))")
    p.add_argument("--p3", type=_float, default=5.0,
                   help="trajectory parameter p3 > 0 [1/s] (default 5, (26); the paper asks p3 > 5 but uses 5)")


def _cmd_simulate(args) -> int:
    from .control import HybridController
    from .errors import ParameterError
    from .simulate import simulate

    if args.save is not None and not args.save.endswith((".npz", ".csv")):
        raise ParameterError(f"--save must name a .npz or .csv file, got {args.save!r}")
    params = params_from(args)
    controller = HybridController(_trajectory_from(args), params=params)
    result = simulate(controller, model_error=model_error_from(args, params), duration=args.duration,
                      timestep=args.timestep, progress=not args.json)
    if args.save:
        result.log.save(args.save)
    if args.json:
        print_json(result.as_dict())
    else:
        for k, v in result.summary.as_dict().items():
            print(f"{k:>13s}: {v}")
        print_arms(result)
        if args.save:
            print(f"log written to {args.save}")
    return 0


def _cmd_reproduce(args) -> int:
    from .gl import require_rendering
    from .reproduce import claims_markdown, reproduce, write_outputs

    require_rendering()  # the video is written last: fail before the runs, not after them
    rep = reproduce(check_mass_matrix=args.check_mass_matrix, progress=True)
    paths = write_outputs(rep, args.out_dir, video=True, progress=True)
    print(claims_markdown(rep))
    s = rep.run26.summary
    print(f"(26): switched at {s.switch_time:.4f} s, peak torque {s.peak_torque:.1f} N m, balanced {s.balanced}")
    for name, path in paths.items():
        print(f"wrote {path}")
    return 0


def _reproduce_outputs(args) -> list:
    from pathlib import Path

    from .reproduce import OUTPUT_FILES

    return [Path(args.out_dir) / name for name in OUTPUT_FILES]


def _register_core(sub) -> None:
    from .check import MAX_SAMPLES

    p = sub.add_parser("check", help="cross-check MuJoCo against the analytic model (1)-(8)",
                       description="Cross-check MuJoCo's mass matrix, bias forces, accelerations, linearization and"
                       " energy against the analytic model at fresh random states; prints the largest errors.")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--samples", type=_int_in(1, MAX_SAMPLES), default=1000,
                   help=f"random states and torques, at most {MAX_SAMPLES} (default 1000)")
    p.add_argument("--seed", type=_int_in(0, SEED_MAX), default=None, help="random seed (default: fresh)")
    add_param_args(p)
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("gains", help="the stabilizer gain K of (19)-(25) by pole placement",
                       description="K from python-control's place such that eig(A - B K) = poles (default the paper's"
                       " -3 -4 -5 -6); tau = -K (z - z*).")
    p.add_argument("--poles", type=_complex, nargs=4, default=[-3.0, -4.0, -5.0, -6.0], metavar="P",
                   help="4 distinct poles with negative real part, complex ones in conjugate pairs")
    p.add_argument("--printed-params", action="store_true", help="use (21) exactly as printed (J1 = 0.083)")
    add_param_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object with K, poles, closed_loop_eigenvalues")
    p.set_defaults(func=_cmd_gains)

    p = sub.add_parser("simulate", help="run the paper's swing-up in MuJoCo and print its summary",
                       description="Closed-loop run from the downward position (22): PD tracking (16) of the planned"
                       " trajectory (9), switch (13), pole-placement stabilizer (19). RK4 at 1 ms by default.")
    add_trajectory_args(p)
    p.add_argument("--duration", type=_float, default=10.0, help="simulated time [s] (default 10)")
    p.add_argument("--timestep", type=_float, default=1e-3, help="physics timestep [s] (default 0.001)")
    p.add_argument("--json", action="store_true", help="print the summary and both arms as one JSON object")
    p.add_argument("--save", metavar="PATH", default=None, help="save the log as .npz or .csv")
    add_param_args(p, model_error=True)
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("reproduce", help="reproduce the paper: runs (23) and (26), figures, claims table",
                       description="Runs the paper's (23) and (26), the scipy reference, and writes Fig. 2, 4, 5, 6"
                       " (PNG), the claims table (Markdown, JSON) and the video of (26) (swingup_p26.mp4, with its"
                       " frame at 0.5 s as swingup_p26.png) into --out-dir.")
    p.add_argument("--out-dir", default="results", help="output folder (default ./results)")
    p.add_argument("--check-mass-matrix", action="store_true",
                   help="compare MuJoCo's mass matrix with N(q) at every controller call")
    p.set_defaults(func=_cmd_reproduce, outputs=_reproduce_outputs)


#: modules (besides this one) that add subcommands with ``register(subparsers)``
_COMMAND_MODULES: list[str] = ["bench", "compare", "render", "search", "robustness"]


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="The vertical Acrobot in MuJoCo with the trajectory-planning swing-up of"
                     " 'A Simple Control Strategy Based on Trajectory Planning for Vertical Acrobot'.")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    _register_core(sub)
    for name in _COMMAND_MODULES:
        importlib.import_module(f"acrobot_mj.{name}").register(sub)
    return parser


#: commands that render offscreen; for them the OpenGL backend is chosen before the parser is built (mujoco
#: reads MUJOCO_GL once, at import). Building the parser imports no mujoco, so --help and --version work
#: whatever MUJOCO_GL holds; every other command checks the variable before its work.
_GL_COMMANDS = ("render", "reproduce", "compare", "bench")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    if sys.stdout is None:  # started with stdout closed (`>&-`): whatever is printed would be lost
        print(f"{PROG}: error: standard output is closed; redirect it to a file or /dev/null", file=sys.stderr)
        return 2
    renders = command in _GL_COMMANDS and not {"-h", "--help", "--no-video"} & set(argv)
    if renders:
        from .gl import ensure_backend

        try:
            ensure_backend()
        except AcrobotError as exc:
            return _fail(command, str(exc))
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        from .gl import check_variable

        with _signals_interrupt(), _named_stdout():
            check_variable()
            _check_outputs(args)
            status = int(args.func(args) or 0)
            sys.stdout.flush()  # a full disk or a closed pipe is reported here, not lost at exit
        return status
    except AcrobotError as exc:
        return _fail(args.command, str(exc))
    except OSError as exc:
        if isinstance(exc, BrokenPipeError):  # e.g. `acrobot-mj gains --json | head -3`
            import os

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
        if exc.filename == "standard output":
            return _fail(args.command, f"cannot write standard output: {exc.strerror or exc}")
        where = f" {exc.filename!r}" if exc.filename else ""
        return _fail(args.command, f"cannot write or read{where}: {exc.strerror or exc}")
    except MemoryError:
        return _fail(args.command, "not enough memory for this size; ask for a smaller run")
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM / SIGHUP (Terminated)
        signum = getattr(exc, "signum", signal.SIGINT)
        what = "interrupted" if signum == signal.SIGINT else f"terminated by {signal.Signals(signum).name}"
        print(f"{PROG} {args.command}: {what}", file=sys.stderr)
        return 128 + signum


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
def _named_stdout():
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
def _signals_interrupt():
    """For the ``with`` block: SIGTERM and SIGHUP raise :class:`Terminated` (once) in the main thread; signals
    that were ignored (e.g. SIGHUP under ``nohup``) stay ignored; the previous handlers are restored on exit."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    raised = []

    def handler(signum, frame):
        if not raised:  # a repeated signal must not interrupt the cleanup of the first
            raised.append(signum)
            raise Terminated(signum)

    previous = {}
    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):  # no SIGHUP on Windows
        if sig is not None and signal.getsignal(sig) not in (signal.SIG_IGN, None):
            previous[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


#: argparse destinations that name outputs: checked before a command starts its work
_OUTPUT_FILES = ("out", "save")
_OUTPUT_FOLDERS = ("out_dir", "stills")


def _check_outputs(args) -> None:
    """Refuse unwritable outputs before the work: the named files and folders and the files a command declares
    with ``set_defaults(outputs=fn)`` (``fn(args)`` -> paths, e.g. the files it writes into its folder); also
    a file named twice, and a file that is also the folder of another output."""
    from pathlib import Path

    from .errors import ParameterError
    from .simulate import check_writable

    for name in _OUTPUT_FOLDERS:
        if getattr(args, name, None):
            check_writable(getattr(args, name), folder=True)
    files = [getattr(args, name) for name in _OUTPUT_FILES if getattr(args, name, None)]
    files += list(getattr(args, "outputs", lambda a: [])(args))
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


def _fail(command: str, message: str) -> int:
    """Print the one-line error of a command and return the exit status 2."""
    print(f"{PROG} {command}: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
