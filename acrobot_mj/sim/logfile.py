"""The log files of acrobot-mj: one writer and one reader for the runs of every arm, and their metadata.

A log is a :class:`~acrobot_mj.sim.runner.SimLog` (the Acrobot runner) or an
:class:`~acrobot_mj.sim.arm_runner.ArmLog` (any arm), in one of two formats:

* ``.npz``: the arrays ``t, z, tau, phase, ref, phases`` (an ArmLog also ``columns``), ``tau_cmd`` when the
  log has it, and ``meta``, a JSON string ``{"log": "SimLog" | "ArmLog", ...metadata}``;
* ``.csv``: a header row of the column names, then ``# key: value`` lines (each value JSON): ``log``,
  ``phases`` and the metadata, then one row per sample (every number to 17 significant digits, so it reads back
  exactly). The commanded torques ``tau_cmd``, when the log has them, are the last columns, named after the
  applied ones with ``_cmd`` (``tau_cmd``; ``tau2_cmd`` for joint 2 of an ArmLog).
  ``numpy.loadtxt(path, delimiter=",", skiprows=1)`` and ``pandas.read_csv(path, comment="#")`` read the table.
  An ArmLog's CSV holds no reference ``ref`` (it reads back as NaN; the plan is in the metadata).

The metadata of a run (:func:`run_metadata`): ``arm`` (:meth:`Arm.as_dict
<acrobot_mj.arm.description.Arm.as_dict>`; ``Arm.from_dict`` restores it), ``simulated_arm`` (only when MuJoCo
simulated another arm: a model error), ``controller`` (its spec, else its qualified name), ``plan`` (the plan's
or the trajectory's parameters, or null), ``timestep`` [s], ``integrator``, ``duration`` [s], ``initial_state``
[rad, rad/s], the ``acrobot-mj`` and ``mujoco`` versions and ``created`` (UTC, ISO 8601).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import re
import warnings
import zipfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

import numpy as np

from acrobot_mj.errors import ParameterError
from acrobot_mj.files import atomic_write
from acrobot_mj import __version__
from acrobot_mj.controllers.protocol import FunctionController
from acrobot_mj.controllers.trajectory import Trajectory

__all__ = ["TWO_LINK_COLUMNS", "KINDS", "arm_columns", "command_columns", "save_log", "read_log", "build",
           "run_metadata", "controller_name", "plan_of", "qualified_name"]

#: the columns of a SimLog: time [s], state [rad, rad/s], elbow torque [N m], phase, planned q2 (9)-(11)
TWO_LINK_COLUMNS = ("t", "q1", "q2", "q1dot", "q2dot", "tau", "phase", "q2bar", "q2bar_dot", "q2bar_ddot")
#: the kinds of log, by class name
KINDS = ("SimLog", "ArmLog")
_META_LINE = re.compile(r"#\s*([A-Za-z_][\w.-]*):\s?(.*)")


def arm_columns(n: int, active) -> tuple:
    """An ArmLog's columns: t, q1..qn, q1dot..qndot, one torque per active joint (0-based ``active``; tau2 for
    joint 2), phase."""
    return (("t",) + tuple(f"q{i + 1}" for i in range(n)) + tuple(f"q{i + 1}dot" for i in range(n))
            + tuple(f"tau{j + 1}" for j in active) + ("phase",))


def command_columns(columns) -> tuple:
    """The names of the commanded torques' columns, after a log's columns: ``_cmd`` after each torque's name."""
    return tuple(f"{c}_cmd" for c in columns if re.fullmatch(r"tau\d*", c))


def _split_commands(header) -> tuple[tuple, int]:
    """``(columns, number of commanded-torque columns)`` of a CSV header: the trailing ``tau*_cmd`` columns, if
    any, must be :func:`command_columns` of the others."""
    header = tuple(header)
    k = sum(1 for c in header if c.endswith("_cmd"))
    columns = header[:len(header) - k]
    if k and header[len(columns):] != command_columns(columns):
        raise ValueError(f"its commanded-torque columns ({', '.join(header[len(columns):])}) are not"
                         f" {', '.join(command_columns(columns))}, last")
    return columns, k


def _arm_layout(columns) -> tuple[int, tuple]:
    """``(n, active)`` of an ArmLog's columns (the commanded torques' columns aside); ValueError if they are not
    :func:`arm_columns` of any arm."""
    columns = _split_commands(columns)[0]
    n = sum(1 for c in columns if re.fullmatch(r"q\d+", c))
    active = tuple(int(c[3:]) - 1 for c in columns if re.fullmatch(r"tau\d+", c))
    if n < 2 or not active or columns != arm_columns(n, active):
        raise ValueError(f"its columns ({', '.join(columns)}) are not a log's: t, q1..qn, q1dot..qndot, one"
                         " tau per active joint, phase")
    return n, active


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


def save_log(path, arrays: dict, columns, table: Callable[[], np.ndarray], *, kind: str = "SimLog",
             phases=(), meta: dict | None = None) -> Path:
    """Write a log atomically (format: the module docstring): ``.npz`` of ``arrays`` with ``meta``, or ``.csv``
    of ``table()`` under a header of ``columns`` and the metadata lines. Returns ``path``."""
    path = Path(path)
    if kind not in KINDS:
        raise ParameterError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    meta = dict(meta or {})
    if path.suffix == ".npz":
        text = _json({"log": kind, **meta})

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                np.savez(f, **arrays, meta=np.array(text))
    elif path.suffix == ".csv":
        lines = [f"# {key}: {_json(value)}\n" for key, value in {"log": kind, "phases": list(phases), **meta}.items()]

        def write(tmp: Path) -> None:
            with open(tmp, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(columns)
                f.writelines(lines)
                w.writerows([_cell(x) for x in row] for row in table())
    else:
        raise ParameterError(f"log file must end in .npz or .csv, got {str(path)!r}")
    return atomic_write(path, write)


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
        names = ("t", "z", "tau", "phase", "ref", "phases") + (("columns",) if kind == "ArmLog" else ())
        missing = [k for k in names if k not in f.files]
        if missing:
            raise ValueError(f"it has no array {', '.join(missing)}")
        out = {k: np.asarray(f[k], dtype=float) for k in ("t", "z", "tau", "phase", "ref")}
        out["tau_cmd"] = np.asarray(f["tau_cmd"], dtype=float) if "tau_cmd" in f.files else None
        out["phases"] = tuple(str(x) for x in np.atleast_1d(f["phases"]).tolist())
        out["columns"] = tuple(str(x) for x in np.atleast_1d(f["columns"]).tolist()) if kind == "ArmLog" else None
    return {**out, "kind": kind, "meta": meta}


def _numbered_phases(phase) -> tuple:
    """Phase names for a CSV without them: tracking, balancing, then "phase N" up to the largest index."""
    known = phase[np.isfinite(phase) & (phase < 64)]
    return ("tracking", "balancing") + tuple(f"phase {i}" for i in range(2, int(known.max(initial=1)) + 1))


def _read_csv(path: Path) -> dict:
    meta: dict = {}
    with open(path, newline="") as f:
        header, n_cmd = _split_commands(next(csv.reader([f.readline()]), []))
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
    kind = meta.pop("log", None)
    if kind is None:
        kind = "SimLog" if tuple(header) == TWO_LINK_COLUMNS else "ArmLog" if _is_arm_header(header) else "SimLog"
    if kind not in KINDS:
        raise ValueError(f"it is a log of kind {kind!r}; known kinds: {', '.join(KINDS)}")
    phases = meta.pop("phases", None)
    if phases is not None and not (isinstance(phases, list) and all(isinstance(p, str) for p in phases)):
        raise ValueError("its phases are not a list of names")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy warns (instead of raising) on an empty file
        a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    columns = TWO_LINK_COLUMNS if kind == "SimLog" else tuple(header)
    if kind == "ArmLog":
        n, active = _arm_layout(columns)
    if tuple(header) != columns:
        raise ValueError(f"its header ({', '.join(header)}) is not a log's ({', '.join(columns)})")
    if a.shape[1] != len(columns) + n_cmd:
        raise ValueError(f"it has {a.shape[1]} columns, its header {len(columns) + n_cmd}")
    a, commanded = a[:, :len(columns)], (a[:, len(columns):] if n_cmd else None)
    if kind == "SimLog":
        out = {"t": a[:, 0], "z": a[:, 1:5], "tau": a[:, 5], "phase": a[:, 6], "ref": a[:, 7:10], "columns": None}
    else:
        nu = len(active)
        out = {"t": a[:, 0], "z": a[:, 1:1 + 2 * n], "tau": a[:, 1 + 2 * n:1 + 2 * n + nu], "phase": a[:, -1],
               "ref": np.full((a.shape[0], nu, 3), np.nan),
               "columns": columns + (command_columns(columns) if n_cmd else ())}
    out["tau_cmd"] = None if commanded is None else commanded.reshape(out["tau"].shape)
    out["phases"] = tuple(phases) if phases is not None else _numbered_phases(out["phase"])
    return {**out, "kind": kind, "meta": meta}


def _is_arm_header(header) -> bool:
    try:
        _arm_layout(header)
    except ValueError:
        return False
    return True


def read_log(path) -> dict:
    """The content of a log file written by :func:`save_log`, checked: a dict with ``kind`` (one of
    :data:`KINDS`), the log's fields ``t, z, tau, phase, ref, phases``, ``tau_cmd`` (None for a log without the
    commanded torques), ``columns`` (an ArmLog's; None for a SimLog) and ``meta`` (the metadata, {} for a file
    written without it).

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
    raw["phase"] = raw["phase"].astype(int)
    return raw


def _check(raw: dict) -> None:
    """ValueError naming the first defect of a log's arrays."""
    if raw["kind"] not in KINDS:
        raise ValueError(f"it is a log of kind {raw['kind']!r}; known kinds: {', '.join(KINDS)}")
    t, z, tau, phase, ref, phases = (raw[k] for k in ("t", "z", "tau", "phase", "ref", "phases"))
    n = t.shape[0] if t.ndim == 1 else -1
    if raw["kind"] == "SimLog":
        want = {"z": (n, 4), "tau": (n,), "ref": (n, 3)}
    else:
        links, active = _arm_layout(raw["columns"])
        want = {"z": (n, 2 * links), "tau": (n, len(active)), "ref": (n, len(active), 3)}
    shapes = {"t": (t, (n,)), "z": (z, want["z"]), "tau": (tau, want["tau"]), "phase": (phase, (n,)),
              "ref": (ref, want["ref"])}
    bad = [f"{k} has shape {v.shape}, expected {w}" for k, (v, w) in shapes.items() if v.shape != w]
    if n < 1 or bad:
        raise ValueError("; ".join(bad) or "it holds no samples")
    commanded = raw.get("tau_cmd")
    if commanded is not None and commanded.shape != tau.shape:
        raise ValueError(f"tau_cmd has shape {commanded.shape}, expected {tau.shape} (as tau)")
    if raw["kind"] == "ArmLog" and _split_commands(raw["columns"])[1] != (0 if commanded is None else tau.shape[1]):
        raise ValueError("its columns name commanded torques (tau*_cmd) if and only if it has tau_cmd")
    for k, v in (("t", t), ("z", z), ("tau", tau), ("tau_cmd", tau if commanded is None else commanded)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{k} is not finite everywhere")
    if not np.all(np.diff(t) > 0):
        raise ValueError("the times t do not increase")
    if not (np.all(np.isfinite(phase)) and np.all(phase == np.round(phase))
            and np.all((0 <= phase) & (phase < len(phases)))):
        raise ValueError(f"the phases must be whole numbers from 0 to {len(phases) - 1} ({', '.join(phases)})")


def build(cls, raw: dict):
    """An instance of the log class ``cls`` (a dataclass whose name is ``raw["kind"]``) from :func:`read_log`."""
    return cls(**{f.name: raw[f.name] for f in dataclasses.fields(cls)})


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
