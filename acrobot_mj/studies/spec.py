"""Controllers by name: the one controller-spec grammar of every command (``--controller SPEC``).

Built-in controllers (the Acrobot ones are designed for the two-link passive-active arm, by default the paper's):

* ``paper``: the paper's hybrid controller with the trajectory (26);
* ``traj:P1,P2,P3``: the paper's controller with the trajectory parameters p1 [s], p2, p3 [1/s] of (9)-(11);
* ``search-best``: the paper's controller with the parameter search's best verified trajectory;
* ``spong``: the energy-based baseline (Drake's AcrobotSpongController law) at 20 N m; ``spong:LIMIT`` at LIMIT
  N m; ``spong-peak`` at the paper's own peak torque with (26);
* ``robust`` or ``robust:KEY=VALUE,...``: the TVLQR-tracked swing-up (options :data:`ROBUST_OPTIONS`);
  ``robust2`` or ``robust2:KEY=VALUE,...``: the robust variant with estimator, recovery and identification
  (options :data:`ROBUST2_OPTIONS`); both take ``plan=FILE.json``, a plan of the elbow in place of (26);
* ``plan:FILE.json``: the paper's method on any arm, one planned trajectory per active joint
  (:class:`~acrobot_mj.controllers.planned.Plan`); or a plan file of ``acrobot-mj plan`` (``"kind":
  "trajectory"``, :class:`~acrobot_mj.controllers.trajectory_plan.TrajectoryPlan`), tracked by TVLQR then balanced by
  LQR (:class:`~acrobot_mj.controllers.tracking.TrajectoryTVLQR`).

A user's own controller: ``MODULE:NAME`` (an importable module, e.g. ``mypkg.control:Balancer``) or
``PATH.py:NAME`` (a Python file, e.g. ``examples/lqr_balancer.py:LQRBalancer``), optionally followed by
``:KEY=VALUE,...`` keyword arguments (numbers, true/false, none, or text). NAME is a class or a factory
function, called with those keywords and with ``arm=`` (the :class:`~acrobot_mj.arm.description.Arm`) when it
takes an ``arm`` parameter; or NAME is a plain function ``f(t, z)``, used as it is. What it gives must satisfy
:class:`~acrobot_mj.controllers.protocol.Controller` or be a plain function; it is built as a
:class:`~acrobot_mj.controllers.protocol.UserController` named ``MODULE:NAME`` (:func:`as_controller`). A KEY given
twice is refused; what an error message repeats of a spec is shortened when it is long.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import inspect
import sys
from pathlib import Path

from acrobot_mj.controllers.protocol import Controller, as_controller, controller_raised
from acrobot_mj.errors import ControllerError, ParameterError, shown
from acrobot_mj.studies.search import best_known_candidate
from acrobot_mj.arm.builtin import arm_from, DEFAULT
from acrobot_mj.controllers.energy import SpongController
from acrobot_mj.controllers.paper import HybridController
from acrobot_mj.controllers.planned import Plan, PlannedController
from acrobot_mj.controllers.adaptive import RobustController
from acrobot_mj.controllers.trajectory import PAPER_26, Trajectory
from acrobot_mj.controllers.trajectory_plan import TrajectoryPlan, is_trajectory_file
from acrobot_mj.controllers.tvlqr import TVLQRController
from acrobot_mj.studies.spec_names import BUILTIN_SPECS, ROBUST2_OPTIONS

__all__ = ["BUILTIN_SPECS", "ROBUST2_OPTIONS", "parse_options", "make", "build", "label", "is_user_spec"]

_ALLOWED = ", ".join(BUILTIN_SPECS) + ", MODULE:NAME[:KEY=VALUE,...] or PATH.py:NAME[:KEY=VALUE,...]"
_BUILTIN_KINDS = ("paper", "traj", "search-best", "spong", "spong-peak", "robust", "robust2", "plan")

#: options of "robust:KEY=VALUE,...": the plan (a plan file of the arm's elbow, default (26)) and the saturation
ROBUST_OPTIONS = {"plan": str, "torque_limit": float}
_ROBUST2_NONE = ("leave", "abort_torque", "torque_limit", "retune_every")


def _value(text: str):
    """A KEY=VALUE value: true/false, none, an int, a float, else the text itself."""
    v = text.strip()
    low = v.lower()
    if low in ("true", "false"):
        return low == "true"
    if low == "none":
        return None
    for kind in (int, float):
        try:
            return kind(v)
        except ValueError:
            pass
    return v


def parse_options(text: str, types: dict | None = None, *, what: str = "controller") -> dict:
    """Keyword arguments from ``"KEY=VALUE,KEY=VALUE"``. With ``types`` (key -> bool, float or str) only those
    keys are allowed and each value must have its type (floats may be none for the keys of ``_ROBUST2_NONE``);
    without, values are read by :func:`_value`. A key given twice is refused."""
    out: dict = {}
    for item in filter(None, (x.strip() for x in text.split(","))):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key.isidentifier() or (types is not None and key not in types):
            allowed = f"KEY one of {list(types)}" if types is not None else "KEY a Python identifier"
            raise ParameterError(f"bad {what} option {shown(item)}; use KEY=VALUE with {allowed}")
        if key in out:
            raise ParameterError(f"{what} option {key} given twice; give each KEY once")
        if types is None:
            out[key] = _value(value)
            continue
        kind, v = types[key], value.strip().lower()
        if kind is bool:
            if v not in ("true", "false"):
                raise ParameterError(f"{what} option {key} must be true or false, got {shown(value)}")
            out[key] = v == "true"
        elif kind is float:
            if v == "none" and key in _ROBUST2_NONE:
                out[key] = None
                continue
            try:
                out[key] = float(v)
            except ValueError:
                raise ParameterError(f"{what} option {key} must be a number, got {shown(value)}") from None
        else:
            out[key] = value.strip() if key == "plan" else v  # a file name keeps its case
    return out


def is_user_spec(spec: str) -> bool:
    """Whether ``spec`` names a user's controller (``MODULE:NAME`` or ``PATH.py:NAME``), not a built-in one."""
    head = spec.partition(":")[0]
    return ":" in spec and head not in _BUILTIN_KINDS


@functools.lru_cache(maxsize=1)
def _paper_peak_torque() -> float:
    from acrobot_mj.sim.runner import simulate  # CLI start-up: the bench parser reads studies.bench, which imports this module; mujoco loads when it runs

    return max(simulate(HybridController(), duration=10.0).summary.peak_torque)


def _search_best():
    return best_known_candidate()


def _acrobot_params(arm, spec: str):
    """The AcrobotParams of a two-link passive-active ``arm`` (None: the paper's), for the Acrobot's controllers."""
    if arm is None:
        return None
    arm = arm_from(arm)
    if arm.joints != ("passive", "active"):
        raise ParameterError(f"controller {shown(spec)} is designed for a two-link Acrobot (joints passive-active);"
                             f" arm {arm.name!r} has joints {'-'.join(arm.joints)}: use plan:FILE.json or your own")
    # the controllers are designed on the rigid-body model; the joints' damping and friction and the motor's torque
    # limit belong to the simulated arm (MuJoCo's joints and ctrlrange)
    return arm.to_params(inertial_only=True)


def _elbow_plan(path: str, arm):
    """The elbow trajectory of plan file ``path`` (:class:`~acrobot_mj.controllers.planned.Plan`) for the
    two-link passive-active ``arm`` (default the paper's)."""
    plan = Plan.load(path, arm=arm_from(DEFAULT if arm is None else arm))
    if tuple(plan.joints) != (1,):
        raise ParameterError(f"plan {path}: the robust controllers need a plan of the elbow (joint 2) alone")
    return plan.trajectories[0]


def _brief(text: str) -> str:
    """``text`` as it is, or shortened by :func:`~acrobot_mj.errors.shown` when it is very long."""
    return text if len(text) <= 300 else shown(text)


def _load_object(target: str, spec: str):
    """The object NAME of ``MODULE:NAME`` or ``PATH.py:NAME``."""
    where, _, name = target.rpartition(":")
    if where.endswith(".py"):
        path = Path(where)
        if not path.is_file():
            raise ParameterError(f"controller {shown(spec)}: no Python file {shown(where)}")
        mod_name = f"_acrobot_mj_user_{abs(hash(str(path.resolve()))):x}"
        module = sys.modules.get(mod_name)
        if module is None:
            loader_spec = importlib.util.spec_from_file_location(mod_name, path)
            module = importlib.util.module_from_spec(loader_spec)
            sys.modules[mod_name] = module
            try:
                loader_spec.loader.exec_module(module)
            except Exception as exc:
                del sys.modules[mod_name]
                raise controller_raised(_brief(target), exc, f"while loading {shown(where)}") from exc
    else:
        if not where or not all(part.isidentifier() for part in where.split(".")):
            raise ParameterError(f"controller {shown(spec)}: {shown(where)} is not a module name; give MODULE:NAME"
                                 " (an importable module, e.g. mypkg.control:Balancer) or PATH.py:NAME")
        try:
            module = importlib.import_module(where)
        except ImportError as exc:
            raise ParameterError(f"controller {shown(spec)}: cannot import module {shown(where)} ({exc}); give an"
                                 " importable module or a PATH.py file") from None
        except Exception as exc:
            raise controller_raised(_brief(target), exc, f"while importing {shown(where)}") from exc
    if not name.isidentifier() or not hasattr(module, name):
        raise ParameterError(f"controller {shown(spec)}: {shown(where)} has no {shown(name)}")
    return getattr(module, name)


def _takes(fn, name: str) -> bool:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    return name in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def _is_plain_controller(fn) -> bool:
    """A function f(t, z) (two positional parameters, no arm): used as the controller itself."""
    if isinstance(fn, type) or _takes(fn, "arm"):
        return False
    try:
        params = [p for p in inspect.signature(fn).parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty]
    except (TypeError, ValueError):
        return False
    return len(params) == 2


def _user(spec: str, arm):
    head, sep, rest = spec.partition(":")
    name, _, opts = rest.partition(":")
    target = f"{head}:{name}"
    obj = _load_object(target, spec)
    target = _brief(target)
    options = parse_options(opts, what=target)
    if _is_plain_controller(obj):
        if options:
            raise ParameterError(f"controller {shown(spec)}: {name} is a function f(t, z); it takes no options")
        return as_controller(obj, name=target)
    kwargs = dict(options)
    if _takes(obj, "arm"):
        kwargs["arm"] = arm_from(DEFAULT if arm is None else arm)
    try:
        made = obj(**kwargs)
    except ControllerError:
        raise
    except Exception as exc:
        raise controller_raised(target, exc, f"in {name}({', '.join(kwargs)})") from exc
    return as_controller(made, name=target)


def make(spec: str, *, arm=None) -> tuple[str, Controller]:
    """``(label, controller)`` of a controller spec (see the module docstring) for ``arm`` (an Arm, a built-in arm
    name or a TOML path; default the paper's (21)).

    Raises:
      ParameterError: an unknown or malformed spec, or a built-in Acrobot controller asked for another arm.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ParameterError(f"controller spec must be a non-empty string; allowed: {_ALLOWED}")
    spec = spec.strip()
    if is_user_spec(spec):
        controller = _user(spec, arm)
        return getattr(controller, "label", spec), controller
    kind, _, arg = spec.partition(":")
    if kind == "plan":
        the_arm = arm_from(DEFAULT if arm is None else arm)
        if not arg:
            raise ParameterError("controller 'plan:FILE.json' needs the plan's file")
        if is_trajectory_file(arg):
            trajectory = TrajectoryPlan.load(arg, arm=the_arm)
            return f"trajectory plan {Path(arg).name}", trajectory.controller()
        plan = Plan.load(arg, arm=the_arm)
        return f"plan {Path(arg).name}", PlannedController(the_arm, plan)
    params = _acrobot_params(arm, spec)
    kw = {} if params is None else {"params": params}
    if spec == "paper":
        return "paper (26)", HybridController(PAPER_26, **kw)
    if spec == "search-best":
        tr = _search_best()
        return f"search best p = ({tr.p1:.3g}, {tr.p2:.4g}, {tr.p3:.4g})", HybridController(tr, **kw)
    if spec == "spong":
        return "energy baseline, 20 N m", SpongController(torque_limit=20.0, **kw)
    if spec == "spong-peak":
        peak = _paper_peak_torque()
        return f"energy baseline, {peak:.0f} N m", SpongController(torque_limit=peak, **kw)
    if kind == "robust" and (arg or spec == "robust"):
        options = parse_options(arg, ROBUST_OPTIONS, what="robust")
        if "plan" in options:
            options["trajectory"] = _elbow_plan(options.pop("plan"), arm)
        return "TVLQR swing-up" + (f" ({arg})" if arg else ""), TVLQRController(**kw, **options)
    if kind == "robust2" and (arg or spec == "robust2"):
        options = parse_options(arg, ROBUST2_OPTIONS, what="robust2")
        if "plan" in options:
            options["tvlqr"] = {"trajectory": _elbow_plan(options.pop("plan"), arm)}
        return "robust2" + (f" ({arg})" if arg else ""), RobustController(**kw, **options)
    if kind == "traj":
        try:
            p1, p2, p3 = (float(x) for x in arg.split(","))
        except ValueError:
            raise ParameterError(f"bad controller spec {shown(spec)}: use traj:P1,P2,P3, three numbers") from None
        return f"paper, p = ({p1:g}, {p2:g}, {p3:g})", HybridController(Trajectory(p1, p2, p3), **kw)
    if kind == "spong" and arg:
        try:
            limit = float(arg)
        except ValueError:
            raise ParameterError(f"bad controller spec {shown(spec)}: use spong:LIMIT, a number [N m]") from None
        return f"energy baseline, {limit:g} N m", SpongController(torque_limit=limit, **kw)
    raise ParameterError(f"unknown controller {shown(spec)}; allowed: {_ALLOWED}")


def build(spec: str, *, arm=None) -> Controller:
    """The controller of ``spec`` (:func:`make` without the label); it carries the spec as ``controller.spec``
    when it allows attributes."""
    controller = make(spec, arm=arm)[1]
    try:
        controller.spec = spec
    except (AttributeError, TypeError):
        pass
    return controller


def label(spec: str, *, arm=None) -> str:
    """The label of ``spec`` in tables and figures (builds the controller)."""
    return make(spec, arm=arm)[0]
