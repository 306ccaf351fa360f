"""The run log of acrobot-mj, :class:`SimLog`, for every arm: its one writer and its one reader, and its metadata.

A log is written in one of two formats:

* ``.npz``: the arrays ``t, z, tau, phase, ref, phases, columns``, ``tau_cmd`` when the log has it, and ``meta``,
  a JSON string ``{"log": "SimLog", ...metadata}``;
* ``.csv``: a header row of the column names (:func:`log_columns`), then ``# key: value`` lines (each value
  JSON): ``log``, ``phases`` and the metadata, then one row per sample (every number to 17 significant digits,
  so it reads back exactly). The columns are t, q1..qn, q1dot..qndot, one torque per active joint (``tau2`` for
  joint 2), phase, the planned angle, rate and acceleration of each active joint (``q2bar, q2bar_dot,
  q2bar_ddot``), then the commanded torques ``tau2_cmd`` ..., when the log has them.
  ``numpy.loadtxt(path, delimiter=",", skiprows=1)`` and ``pandas.read_csv(path, comment="#")`` read the table.

Files of two other layouts read as a :class:`SimLog` too: kind ``SimLog`` of the two-link Acrobot
(columns ``t, q1, q2, q1dot, q2dot, tau, phase, q2bar, q2bar_dot, q2bar_ddot[, tau_cmd]``, ``tau`` one value per
sample) and kind ``ArmLog`` of any arm (no planned columns in its CSV: ``ref`` reads back as NaN).

The metadata of a run (:func:`run_metadata`): ``arm`` (:meth:`Arm.as_dict
<acrobot_mj.arm.description.Arm.as_dict>`; ``Arm.from_dict`` restores it), ``simulated_arm`` (only when MuJoCo
simulated another arm: a model error), ``controller`` (its spec, else its qualified name), ``plan`` (the plan's
or the trajectory's parameters, or null), ``timestep`` [s], ``integrator``, ``duration`` [s], ``initial_state``
[rad, rad/s], the ``acrobot-mj`` and ``mujoco`` versions and ``created`` (UTC, ISO 8601).
"""

from __future__ import annotations

import csv
import dataclasses
from dataclasses import dataclass, field
import json
import re
import warnings
import zipfile
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from acrobot_mj.errors import ParameterError
from acrobot_mj.files import atomic_write
from acrobot_mj import __version__
from acrobot_mj.controllers.protocol import FunctionController
from acrobot_mj.controllers.trajectory import Trajectory

__all__ = ["SimLog", "KINDS", "arm_columns", "ref_columns", "command_columns", "log_columns", "read_log",
           "run_metadata", "controller_name", "plan_of", "qualified_name"]

#: the columns of the two-link layout of kind "SimLog" without ``columns`` (one torque ``tau``), which reads too
_TWO_LINK_COLUMNS = ("t", "q1", "q2", "q1dot", "q2dot", "tau", "phase", "q2bar", "q2bar_dot", "q2bar_ddot")
#: the kinds of log a file may name: "SimLog", and "ArmLog" of the n-link layout without planned columns
KINDS = ("SimLog", "ArmLog")
_META_LINE = re.compile(r"#\s*([A-Za-z_][\w.-]*):\s?(.*)")


def arm_columns(n: int, active) -> tuple:
    """t, q1..qn, q1dot..qndot, one torque per active joint (0-based ``active``; tau2 for joint 2), phase."""
    return (("t",) + tuple(f"q{i + 1}" for i in range(n)) + tuple(f"q{i + 1}dot" for i in range(n))
            + tuple(f"tau{j + 1}" for j in active) + ("phase",))


def ref_columns(active) -> tuple:
    """The planned angle, rate and acceleration of each active joint: q2bar, q2bar_dot, q2bar_ddot for joint 2."""
    return tuple(f"q{j + 1}bar{s}" for j in active for s in ("", "_dot", "_ddot"))


def command_columns(columns) -> tuple:
    """The names of the commanded torques' columns, after a log's columns: ``_cmd`` after each torque's name."""
    return tuple(f"{c}_cmd" for c in columns if re.fullmatch(r"tau\d*", c))


def log_columns(n: int, active, *, commanded: bool = True) -> tuple:
    """A log's columns for an arm of ``n`` joints with motors on ``active``: :func:`arm_columns`,
    :func:`ref_columns`, then (``commanded``) :func:`command_columns`."""
    base = arm_columns(n, active)
    return base + ref_columns(active) + (command_columns(base) if commanded else ())


def _layout(columns, what: str = "columns") -> tuple[int, tuple, bool, int]:
    """``(n, active, has_ref, commanded)`` of a log's columns (``what``: "columns", or a CSV's "header");
    ValueError if they are none of the layouts."""
    columns = tuple(columns)
    if columns[:len(_TWO_LINK_COLUMNS)] == _TWO_LINK_COLUMNS and columns[len(_TWO_LINK_COLUMNS):] in ((), ("tau_cmd",)):
        return 2, (1,), True, len(columns) - len(_TWO_LINK_COLUMNS)
    n = sum(1 for c in columns if re.fullmatch(r"q\d+", c))
    active = tuple(int(c[3:]) - 1 for c in columns if re.fullmatch(r"tau\d+", c))
    base = arm_columns(n, active)
    rest = columns[len(base):]
    has_ref = rest[:3 * len(active)] == ref_columns(active) and bool(active)
    rest = rest[3 * len(active):] if has_ref else rest
    if n < 2 or not active or columns[:len(base)] != base or rest not in ((), command_columns(base)):
        raise ValueError(f"its {what} ({', '.join(columns)}) {'is' if what == 'header' else 'are'} not a log's: t,"
                         " q1..qn, q1dot..qndot, one"
                         " tau per active joint, phase, the planned q, qdot, qddot of each, the commanded taus")
    return n, active, has_ref, len(rest)


def _json(value) -> str:
    def plain(x):
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
        raise TypeError(f"a {type(x).__name__}")

    try:
        return json.dumps(value, allow_nan=False, default=plain)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"a log's metadata must be JSON data (finite numbers, text, lists, dicts); got {exc}")\
            from None


@dataclass(frozen=True)
class SimLog:
    """Time series of one closed-loop run on an arm of n joints and nu motors, one sample per physics step
    (steps + 1 samples, T).

    Attributes:
      t: time [s], shape (T,).
      z: state (q, qdot) [rad, rad/s], shape (T, 2n); the Acrobot's (q1, q2, q1dot, q2dot).
      tau: torques applied to the active joints [N m], shape (T, nu): the motors' forces (MuJoCo's
        ``actuator_force``, the commands after each motor's ``ctrlrange``/``forcerange`` clamp,
        :func:`acrobot_mj.sim.actuation.applied_torque`) at each step's first control call (its first RK4 stage);
        the last sample's is the controller's output at the final state, clamped alike.
      phase: controller phase index per sample, shape (T,); names in ``phases``.
      ref: planned angle, rate, acceleration of each active joint [rad, rad/s, rad/s^2], shape (T, nu, 3) ((9)-(11)
        for the Acrobot's elbow); NaN for controllers without a plan.
      phases: names of the phase indices.
      columns: the names of the columns of :meth:`table` (:func:`log_columns` of the arm; the commanded torques'
        only when the log has ``tau_cmd``).
      meta: what made the run (:func:`run_metadata`: arm, controller, plan, timestep, versions ...), saved and
        loaded with the log; {} if unknown.
      tau_cmd: the commands the callback wrote at the same calls (the controller's output, after any wrapper
        such as :class:`~acrobot_mj.sim.disturb.Disturbed`) [N m], shape (T, nu); None if not recorded.
    """

    t: np.ndarray
    z: np.ndarray
    tau: np.ndarray
    phase: np.ndarray
    ref: np.ndarray
    phases: tuple
    columns: tuple
    meta: dict = field(default_factory=dict, compare=False, repr=False)
    tau_cmd: np.ndarray | None = field(default=None, compare=False, repr=False)

    def table(self) -> np.ndarray:
        """All :attr:`columns` as one (T, len(columns)) array."""
        extra = [] if self.tau_cmd is None else [self.tau_cmd]
        return np.column_stack([self.t, self.z, self.tau, self.phase, self.ref.reshape(len(self.t), -1), *extra])

    def as_columns(self) -> dict:
        """Column name -> 1-D array of the samples, e.g. for ``pandas.DataFrame(log.as_columns())``."""
        return dict(zip(self.columns, self.table().T))

    def save(self, path) -> Path:
        """Save as ``.npz`` (arrays, phase names, columns, metadata) or ``.csv`` (header row of :attr:`columns`,
        metadata lines, one row per sample), atomically (format: :mod:`acrobot_mj.sim.logfile`)."""
        path = Path(path)
        meta = dict(self.meta or {})
        if path.suffix == ".npz":
            text = _json({"log": "SimLog", **meta})
            extra = {} if self.tau_cmd is None else {"tau_cmd": self.tau_cmd}
            arrays = {"t": self.t, "z": self.z, "tau": self.tau, "phase": self.phase, "ref": self.ref,
                      "phases": np.array(self.phases), "columns": np.array(self.columns), **extra}

            def write(tmp: Path) -> None:
                with open(tmp, "wb") as f:
                    np.savez(f, **arrays, meta=np.array(text))
        elif path.suffix == ".csv":
            lines = [f"# {key}: {_json(value)}\n"
                     for key, value in {"log": "SimLog", "phases": list(self.phases), **meta}.items()]

            def write(tmp: Path) -> None:
                with open(tmp, "w", newline="") as f:
                    w = csv.writer(f)
                    w.writerow(self.columns)
                    f.writelines(lines)
                    w.writerows([_cell(x) for x in row] for row in self.table())
        else:
            raise ParameterError(f"log file must end in .npz or .csv, got {str(path)!r}")
        return atomic_write(path, write)

    @classmethod
    def load(cls, path) -> "SimLog":
        """Read a log written by :meth:`save` (either format), or of one of the other layouts (the module doc),
        with its metadata.

        Raises:
          ParameterError: the file is not a log (:func:`read_log`: one line naming the file and what is wrong).
            A CSV written without phase names reads phases 0 and 1 as tracking and balancing, higher ones as
            "phase N".
        """
        raw = read_log(path)
        return cls(**{f.name: raw[f.name] for f in dataclasses.fields(cls)})


def _cell(x) -> str:
    """A CSV cell: the shortest text that reads back as the float ``x`` (``0.003``), integral values without ``.0``."""
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


def _meta_object(text: str) -> dict:
    try:
        meta = json.loads(text)
    except ValueError:
        meta = None
    if not isinstance(meta, dict):
        raise ValueError("its meta entry is not a JSON object")
    return meta


def _read_npz(path: Path) -> dict:
    if path.is_file() and not zipfile.is_zipfile(path):
        raise ValueError("it is not an .npz file (a zip archive of arrays)")
    with np.load(path, allow_pickle=False) as f:
        meta = _meta_object(str(f["meta"].item())) if "meta" in f.files else {}
        kind = meta.pop("log", "ArmLog" if "columns" in f.files else "SimLog")
        if kind not in KINDS:
            raise ValueError(f"it is a log of kind {kind!r}; known kinds: {', '.join(KINDS)}")
        two_link = "columns" not in f.files and kind == "SimLog"  # the two-link layout of one torque
        names = ("t", "z", "tau", "phase", "ref", "phases") + (() if two_link else ("columns",))
        missing = [k for k in names if k not in f.files]
        if missing:
            raise ValueError(f"it has no array {', '.join(missing)}")
        out = {k: np.asarray(f[k], dtype=float) for k in ("t", "z", "tau", "phase", "ref")}
        out["tau_cmd"] = np.asarray(f["tau_cmd"], dtype=float) if "tau_cmd" in f.files else None
        out["phases"] = tuple(str(x) for x in np.atleast_1d(f["phases"]).tolist())
        columns = _TWO_LINK_COLUMNS if two_link else tuple(str(x) for x in np.atleast_1d(f["columns"]).tolist())
    n, active, _, _ = _layout(columns)
    if two_link:  # one motor: tau (T,), ref (T, 3)
        out["tau"], out["ref"] = out["tau"][:, None], out["ref"][:, None, :]
        out["tau_cmd"] = None if out["tau_cmd"] is None else out["tau_cmd"][:, None]
    out["columns"] = log_columns(n, active, commanded=out["tau_cmd"] is not None)
    return {**out, "meta": meta, "_declared": None if two_link else columns}


def _numbered_phases(phase) -> tuple:
    """Phase names for a CSV without them: tracking, balancing, then "phase N" up to the largest index."""
    known = phase[np.isfinite(phase) & (phase < 64)]
    return ("tracking", "balancing") + tuple(f"phase {i}" for i in range(2, int(known.max(initial=1)) + 1))


def _read_csv(path: Path) -> dict:
    meta: dict = {}
    with open(path, newline="") as f:
        header = tuple(next(csv.reader([f.readline()]), []))
        for number, line in enumerate(f, 2):
            if not line.startswith("#"):
                break
            m = _META_LINE.fullmatch(line.rstrip("\r\n"))
            if m is None:
                raise ValueError(f"line {number} is not a '# key: value' metadata line")
            try:
                meta[m.group(1)] = json.loads(m.group(2))
            except ValueError:
                raise ValueError(f"the value of {m.group(1)!r} on line {number} is not JSON") from None
    kind = meta.pop("log", "SimLog")
    if kind not in KINDS:
        raise ValueError(f"it is a log of kind {kind!r}; known kinds: {', '.join(KINDS)}")
    phases = meta.pop("phases", None)
    if phases is not None and not (isinstance(phases, list) and all(isinstance(p, str) for p in phases)):
        raise ValueError("its phases are not a list of names")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy warns (instead of raising) on an empty file
        a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    n, active, has_ref, n_cmd = _layout(header, "header")
    if a.shape[1] != len(header):
        raise ValueError(f"it has {a.shape[1]} columns, its header {len(header)}")
    nu, T = len(active), a.shape[0]
    k = 1 + 2 * n
    out = {"t": a[:, 0], "z": a[:, 1:k], "tau": a[:, k:k + nu], "phase": a[:, k + nu]}
    k += nu + 1
    out["ref"] = a[:, k:k + 3 * nu].reshape(T, nu, 3) if has_ref else np.full((T, nu, 3), np.nan)
    k += 3 * nu if has_ref else 0
    out["tau_cmd"] = a[:, k:k + nu] if n_cmd else None
    out["columns"] = log_columns(n, active, commanded=bool(n_cmd))
    out["phases"] = tuple(phases) if phases is not None else _numbered_phases(out["phase"])
    return {**out, "meta": meta}


def read_log(path) -> dict:
    """The content of a log file (:meth:`SimLog.save`, or another layout of the module doc), checked: a dict of
    :class:`SimLog`'s fields ``t, z, tau, phase, ref, phases, columns, tau_cmd`` (None for a log without the
    commanded torques) and ``meta`` (the metadata, {} for a file written without it).

    Raises:
      ParameterError: one line naming the file and what is wrong: not .npz or .csv, unreadable, not a log (a
        missing array or column, a foreign header or metadata line, mismatched lengths, non-finite or
        non-increasing times, non-finite states or torques, phases that are not indices of ``phases``).
    """
    path = Path(path)
    if path.suffix not in (".npz", ".csv"):
        raise ParameterError(f"log file must end in .npz or .csv, got {str(path)!r}")
    try:
        raw = _read_npz(path) if path.suffix == ".npz" else _read_csv(path)
        _check(raw)
    except (OSError, ValueError, KeyError, IndexError, EOFError, Warning, zipfile.BadZipFile) as exc:
        why = (exc.strerror if isinstance(exc, OSError) else None) or " ".join(str(exc).split()) or type(exc).__name__
        raise ParameterError(f"cannot read the log {str(path)!r}: {why}") from None
    raw.pop("_declared", None)
    raw["phase"] = raw["phase"].astype(int)
    return raw


def _check(raw: dict) -> None:
    """ValueError naming the first defect of a log's arrays."""
    t, z, tau, phase, ref, phases = (raw[k] for k in ("t", "z", "tau", "phase", "ref", "phases"))
    links, active, _, _ = _layout(raw["columns"])
    n = t.shape[0] if t.ndim == 1 else -1
    shapes = {"t": (t, (n,)), "z": (z, (n, 2 * links)), "tau": (tau, (n, len(active))), "phase": (phase, (n,)),
              "ref": (ref, (n, len(active), 3))}
    bad = [f"{k} has shape {v.shape}, expected {w}" for k, (v, w) in shapes.items() if v.shape != w]
    if n < 1 or bad:
        raise ValueError("; ".join(bad) or "it holds no samples")
    commanded = raw.get("tau_cmd")
    if commanded is not None and commanded.shape != tau.shape:
        raise ValueError(f"tau_cmd has shape {commanded.shape}, expected {tau.shape} (as tau)")
    declared = raw.get("_declared")
    if declared is not None and _layout(declared)[3] != (0 if commanded is None else tau.shape[1]):
        raise ValueError("its columns name commanded torques (tau*_cmd) if and only if it has tau_cmd")
    for k, v in (("t", t), ("z", z), ("tau", tau), ("tau_cmd", tau if commanded is None else commanded)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{k} is not finite everywhere")
    if not np.all(np.diff(t) > 0):
        raise ValueError("the times t do not increase")
    if not (np.all(np.isfinite(phase)) and np.all(phase == np.round(phase))
            and np.all((0 <= phase) & (phase < len(phases)))):
        raise ValueError(f"the phases must be whole numbers from 0 to {len(phases) - 1} ({', '.join(phases)})")


# --- metadata ----------------------------------------------------------------------------------------------


def qualified_name(obj) -> str:
    """``module.QualName`` of a class or function."""
    return f"{getattr(obj, '__module__', None) or '?'}.{getattr(obj, '__qualname__', type(obj).__name__)}"


def controller_name(controller) -> str:
    """What made a run: the controller's spec (``controller.spec``, set by
    :func:`acrobot_mj.studies.spec.build`), else the qualified name of its class (of the function, for a
    plain function)."""
    spec = getattr(controller, "spec", None)
    if isinstance(spec, str):
        return spec
    if isinstance(controller, FunctionController):
        return qualified_name(controller.fn)
    return qualified_name(type(controller))


def plan_of(controller) -> dict | None:
    """The controller's plan (:meth:`Plan.as_dict <acrobot_mj.controllers.planned.Plan.as_dict>`), else its
    trajectory's parameters ``{"p1", "p2", "p3", "q2s", "q2e"}`` of (9), else None."""
    plan = getattr(controller, "plan", None)
    if callable(getattr(plan, "as_dict", None)):
        return plan.as_dict()
    trajectory = getattr(controller, "trajectory", None)
    if isinstance(trajectory, Trajectory):
        return {f.name: getattr(trajectory, f.name) for f in dataclasses.fields(trajectory)}
    return None


def run_metadata(controller, *, arm, simulated_arm, timestep: float, integrator: str, duration: float,
                 initial_state, **extra) -> dict:
    """The metadata of one run (keys: the module docstring; ``extra`` entries are added as they are)."""
    import mujoco

    meta = {"arm": arm.as_dict()}
    if simulated_arm != arm:
        meta["simulated_arm"] = simulated_arm.as_dict()
    meta.update({"controller": controller_name(controller), "plan": plan_of(controller), "timestep": float(timestep),
                 "integrator": str(integrator), "duration": float(duration),
                 "initial_state": [float(x) for x in initial_state], **extra, "acrobot-mj": __version__,
                 "mujoco": mujoco.__version__, "created": datetime.now(timezone.utc).isoformat(timespec="seconds")})
    return meta
