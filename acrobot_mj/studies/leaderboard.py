"""The double_pendulum project's simulation performance criteria and their score v2 (acrobot), from a run's log.

Followed source (dfki-ric-underactuated-lab/double_pendulum): ``src/python/double_pendulum/analysis/leaderboard.py``
@ 03b4df75 (``get_swingup_time`` with ``method="height", height=0.9, has_to_stay=True``, ``get_max_tau``,
``get_energy``, ``get_integrated_torque``, ``get_torque_cost``, ``get_tau_smoothness``, ``get_velocity_cost`` and
the ``score_version="v2"`` branch of ``leaderboard_scores``). The v2 weights and normalisers are those of
``leaderboard/acrobot/simulation_v2/create_leaderboard.py`` @ 03b4df75 and @ 699c9349 (the same as the
pendubot's file); the acrobot page ``real_ai_gym_leaderboard: leaderboards/acrobot_simulation_performance_leaderboard_v2.md``
@ 0bd91b13 lists the same normalisers, and the published acrobot ``scores.csv`` files are reproduced from their
criteria by :func:`score_v2` (``tests/test_leaderboard.py``). Notes: ``docs/research/baselines.md`` section 2.1.

Their log: rows k = 0 .. N - 1 of (t_k, x_k, u_k), u_k the torque applied over [t_k, t_k + dt] (their
``save_trajectory`` truncates the N + 1 states to the N torques, so the final state is dropped). Ours
(:class:`acrobot_mj.sim.runner.SimLog`) has n + 1 samples with ``tau[k]`` the torque of step k's first RK4 stage
and ``tau[n]`` the controller's output at the final state (applied never): :func:`log_criteria` drops the last
sample, the same rows. Their sums run over ``U[:-1]`` and ``diff(T)`` of those rows, as ported here.

Angles: their q1 = 0 hangs down, ours is upright (q1_theirs = q1_ours + pi); none of the criteria depends on the
offset, and the tip height is taken from :func:`acrobot_mj.arm.paper_model.tip_position` (z up, shoulder at 0).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from types import MappingProxyType

import numpy as np

from acrobot_mj.errors import ParameterError, AcrobotError
from acrobot_mj.arm.paper_model import tip_position
from acrobot_mj.studies.robustness.runs import check_controller, nominal_run
from acrobot_mj.studies.robustness.setup import Setup
from acrobot_mj.studies.spec import make

__all__ = ["V2_WEIGHTS", "V2_NORMALIZE", "SWINGUP_HEIGHT", "DURATION", "TIMESTEP", "Criteria", "swingup_time",
           "criteria", "log_criteria", "score_v2", "score_runs", "their_entries", "leaderboard_markdown",
           "TABLE_BEGIN", "TABLE_END", "read_page", "splice_table"]

#: weights of the v2 simulation leaderboard (a weight of 0 leaves the criterion out of the score)
V2_WEIGHTS = MappingProxyType({"swingup_time": 1.0, "max_tau": 0.0, "energy": 1.0, "integ_tau": 0.0,
                               "tau_cost": 1.0, "tau_smoothness": 1.0, "velocity_cost": 1.0})
#: normalisers of the v2 simulation leaderboard [s, N m, J, N m s, N^2 m^2 s, N m, rad^2/s]
V2_NORMALIZE = MappingProxyType({"swingup_time": 20.0, "max_tau": 1.0, "energy": 60.0, "integ_tau": 1.0,
                                 "tau_cost": 20.0, "tau_smoothness": 0.1, "velocity_cost": 400.0})
#: the tip must stay above this fraction of the reach L1 + L2 (their threshold line, 0.45 m on their arm)
SWINGUP_HEIGHT = 0.9
#: their simulation settings: 10 s at a 2 ms RK4 step from hanging at rest
DURATION = 10.0
TIMESTEP = 2e-3


@dataclass(frozen=True)
class Criteria:
    """The criteria of one run, in their units.

    Attributes:
      success: the tip ends above the line (``swingup_time < T[-1]``).
      swingup_time [s]: when the tip entered the region above the line for the last time (``T[-1]`` if never).
      energy [J]: sum over the joints of |dq * u|; max_tau [N m]: max |u|; integ_tau [N m s]: sum |u| dt;
      tau_cost [N^2 m^2 s]: sum u^T u dt; tau_smoothness [N m]: std of the torque changes, summed over the joints;
      velocity_cost [rad^2/s]: sum qdot^T qdot dt.
    """

    success: bool
    swingup_time: float
    energy: float
    max_tau: float
    integ_tau: float
    tau_cost: float
    tau_smoothness: float
    velocity_cost: float

    def as_dict(self) -> dict:
        return asdict(self)


def swingup_time(t, tip_height, threshold: float) -> float:
    """Their ``get_swingup_time(method="height", has_to_stay=True)``: the time of the first sample of the final
    run of samples with the tip above ``threshold`` [m], scanned back from the second-to-last sample (the last
    sample is never tested, the first never reached); ``t[-1]`` when the second-to-last sample is below."""
    up = np.asarray(tip_height) > threshold
    index = len(t) - 1
    for i in range(len(up) - 2, 0, -1):
        if up[i]:
            index = i
        else:
            break
    return float(t[index])


def criteria(t, q, qdot, u, *, tip_height, threshold: float) -> Criteria:
    """The criteria of their rows: t (N,) [s], q and qdot (N, 2) [rad, rad/s], u (N, 2) joint torques [N m]
    (u[k] applied over [t_k, t_{k+1}]), the tip height (N,) [m] and the line [m]."""
    t = np.asarray(t, dtype=float)
    q, qdot, u = (np.asarray(x, dtype=float) for x in (q, qdot, u))
    n = t.shape[0]
    if n < 2 or q.shape != (n, 2) or qdot.shape != (n, 2) or u.shape != (n, 2):
        raise ParameterError(f"criteria need N >= 2 rows of t (N,), q, qdot, u (N, 2); got t {t.shape}, q {q.shape},"
                             f" qdot {qdot.shape}, u {u.shape}")
    dt = np.diff(t)
    time = swingup_time(t, tip_height, threshold)
    return Criteria(
        success=bool(time < t[-1]),
        swingup_time=time,
        energy=float(sum(np.sum(np.abs(np.diff(q[:, j]) * u[:-1, j])) for j in range(2))),
        max_tau=float(np.max(np.abs(u))),
        integ_tau=float(sum(np.sum(np.abs(u[:-1, j]) * dt) for j in range(2))),
        tau_cost=float(np.einsum("ij, i, ij", u[:-1], dt, u[:-1])),
        tau_smoothness=float(sum(np.std(np.diff(u[:, j])) for j in range(2))),
        velocity_cost=float(np.einsum("ij, i, ij", qdot[:-1], dt, qdot[:-1])),
    )


def log_criteria(log, params, *, height: float = SWINGUP_HEIGHT) -> Criteria:
    """The criteria of one of our runs (a :class:`~acrobot_mj.sim.runner.SimLog` of the two-link Acrobot, whose
    ``tau`` is the elbow torque applied; the shoulder's is 0), on their rows (the last sample dropped), with the
    line at ``height`` (L1 + L2) of ``params`` (the arm's :class:`~acrobot_mj.arm.params.AcrobotParams`)."""
    z = np.asarray(log.z)[:-1]
    tau = np.asarray(log.tau, dtype=float).reshape(len(log.t), -1)[:-1, -1]
    u = np.column_stack([np.zeros_like(tau), tau])
    tip = tip_position(z[:, :2], params)[:, 1]
    return criteria(np.asarray(log.t)[:-1], z[:, :2], z[:, 2:], u, tip_height=tip,
                    threshold=height * (params.L1 + params.L2))


def score_v2(c: Criteria, *, weights=V2_WEIGHTS, normalize=V2_NORMALIZE) -> float:
    """Their score v2: ``success (1 - 1/K sum_i tanh(pi w_i c_i / n_i))`` over the 7 criteria, K the number of
    nonzero weights (5 in the v2 leaderboard); in [0, 1], 1 only for a success at no cost, 0 for a failure."""
    keys = ("swingup_time", "max_tau", "energy", "integ_tau", "tau_cost", "tau_smoothness", "velocity_cost")
    nonzero = sum(1 for k in keys if weights[k] != 0.0)
    values = c.as_dict()
    total = sum(math.tanh(math.pi * weights[k] * values[k] / normalize[k]) for k in keys)
    return float(int(c.success) * (1.0 - 1.0 / nonzero * total))


# --- runs ------------------------------------------------------------------------------------------------------


def score_runs(specs, *, arm=None, duration: float = DURATION, timestep: float = TIMESTEP) -> dict:
    """Run each controller spec of :mod:`acrobot_mj.studies.spec`, built for ``arm`` (a built-in name, a TOML
    path or an Arm; default the paper's), for ``duration`` [s] at ``timestep`` [s] from hanging at rest on that arm
    (:func:`acrobot_mj.studies.robustness.runs.nominal_run`: its damping and friction, and its elbow torque limit clipping
    the applied torque) by their simulator's step (protocol ``"double_pendulum"``: the controller once per step, its
    torque held over the step); returns spec -> ``{"label", "criteria", "score", "peak_torque"}``. A run that
    diverges scores 0 (criteria None)."""
    setup = Setup.of(arm, protocol="double_pendulum")
    built = {}
    for spec in specs:  # every controller is built (and checked) before the first run
        built[spec] = make(spec, arm=setup.arm)
        check_controller(built[spec][1], spec, setup)
    out = {}
    for spec, (label, controller) in built.items():
        try:
            r = nominal_run(controller, duration=duration, timestep=timestep, setup=setup)
        except AcrobotError:
            out[spec] = {"label": label, "criteria": None, "score": 0.0, "peak_torque": None}
            continue
        c = log_criteria(r.log, setup.params)
        out[spec] = {"label": label, "criteria": c.as_dict(), "score": score_v2(c),
                     "peak_torque": max(r.summary.peak_torque)}
    return out


# --- the table beside theirs ------------------------------------------------------------------------------------


def their_entries() -> dict:
    """Their published acrobot entries (``double_pendulum_leaderboard.toml`` beside this module): ``{"simulation":
    [...], "robustness": [...], "sources": {...}}``, each entry with its name, numbers and source."""
    import importlib.resources
    import tomllib

    text = importlib.resources.files("acrobot_mj.studies").joinpath("double_pendulum_leaderboard.toml").read_text(
        encoding="utf-8")
    return tomllib.loads(text)


def _f(x, digits: int) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def leaderboard_markdown(theirs: dict, *, ours_simulation: dict | None = None, ours_robustness: dict | None = None,
                         arm_name: str = "") -> str:
    """Two Markdown tables (simulation v2, robustness v2), their entries and ours sorted by score.

    Args:
      theirs: :func:`their_entries`.
      ours_simulation: :func:`score_runs`' result (spec -> entry), or None.
      ours_robustness: the ``controllers`` of a ``robustness.json`` (name -> {"overall", "categories": {name:
        {"score"}}}), or None.
      arm_name: the arm our rows ran on, for their label.
    """
    where = f" (acrobot-mj, {arm_name})" if arm_name else " (acrobot-mj)"
    rows = []
    for e in theirs["simulation"]:
        rows.append((e["score"], f"| {e['name']} | {e['success']} | {_f(e['swingup_time'], 2)} | {_f(e['energy'], 2)}"
                     f" | {_f(e['tau_cost'], 2)} | {_f(e['tau_smoothness'], 3)} | {_f(e['velocity_cost'], 2)}"
                     f" | **{e['score']:.3f}** | {e['source']} |"))
    for spec, e in (ours_simulation or {}).items():
        c = e["criteria"] or {}
        ok = "1/1" if c.get("success") else "0/1"
        rows.append((e["score"], f"| {e['label']}{where} | {ok} | {_f(c.get('swingup_time'), 2)}"
                     f" | {_f(c.get('energy'), 2)} | {_f(c.get('tau_cost'), 2)} | {_f(c.get('tau_smoothness'), 3)}"
                     f" | {_f(c.get('velocity_cost'), 2)} | **{e['score']:.3f}** | measured: `acrobot-mj score` |"))
    sim = ["| controller | swing-up success | swing-up time [s] | energy [J] | torque cost [N² m² s] |"
           " torque smoothness [N m] | velocity cost [rad²/s] | score v2 | source |",
           "|---" * 9 + "|", *[r for _, r in sorted(rows, key=lambda x: -x[0])]]
    cats = ("model", "velocity_noise", "torque_noise", "torque_response", "delay", "perturbation")
    rows = []
    for e in theirs["robustness"]:
        rows.append((e["overall"], f"| {e['name']} | " + " | ".join(f"{e[c]:.1f}" for c in cats)
                     + f" | **{e['overall']:.3f}** | {e['source']} |"))
    for name, r in (ours_robustness or {}).items():
        got = r["categories"]
        rows.append((r["overall"], f"| {name}{where} | "
                     + " | ".join(f"{100 * got[c]['score']:.1f}" if c in got else "-" for c in cats)
                     + f" | **{r['overall']:.3f}** | measured: `acrobot-mj robustness` |"))
    rob = ["| controller | model [%] | velocity noise [%] | torque noise [%] | torque response [%] | time delay [%] |"
           " perturbations [%] | overall | source |", "|---" * 9 + "|",
           *[r for _, r in sorted(rows, key=lambda x: -x[0])]]
    return ("### Simulation leaderboard v2 (acrobot)\n\n" + "\n".join(sim)
            + "\n\n### Robustness leaderboard v2 (acrobot)\n\n" + "\n".join(rob) + "\n")


#: the markers of the generated block in a Markdown page (:func:`splice_table`)
TABLE_BEGIN = "<!-- leaderboard table: generated by acrobot-mj score --table; do not edit by hand -->"
TABLE_END = "<!-- end of the generated leaderboard table -->"


def _check_markers(page: str, source: str) -> None:
    begin = page.find(TABLE_BEGIN)
    if begin < 0 or page.find(TABLE_END, begin) < 0:
        raise ParameterError(f"{source}: this page has no generated-table markers ({TABLE_BEGIN!r}, then"
                             f" {TABLE_END!r}), and only the block between them is replaced; add them where the"
                             " table belongs, or give a new file name")


def read_page(path) -> str | None:
    """The text of the Markdown page ``path`` that :func:`splice_table` will update, or None when there is no
    such file yet (the table alone is written). A page that is not UTF-8 text or lacks the markers (
    :data:`TABLE_BEGIN`, then :data:`TABLE_END`) raises ParameterError: only the block between them is ever
    replaced."""
    from pathlib import Path

    path = Path(path)
    if not path.exists():
        return None
    try:
        page = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{str(path)}: not UTF-8 text (byte {exc.start}); --table updates a UTF-8 Markdown"
                             " page") from None
    _check_markers(page, str(path))
    return page


def splice_table(page: str | None, table: str) -> str:
    """``page`` with the block between :data:`TABLE_BEGIN` and :data:`TABLE_END` replaced by ``table``; the block
    alone when ``page`` is None. A page without the markers raises ParameterError (nothing else is replaced)."""
    block = f"{TABLE_BEGIN}\n\n{table.rstrip()}\n\n{TABLE_END}"
    if page is None:
        return block + "\n"
    _check_markers(page, "the page")
    head, _, rest = page.partition(TABLE_BEGIN)
    _, _, tail = rest.partition(TABLE_END)
    return head + block + tail
