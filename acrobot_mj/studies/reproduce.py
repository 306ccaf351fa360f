"""The reproduction of the paper: its runs (23) and (26), its figures, and a table of its claims.

:func:`reproduce` runs everything and returns a :class:`Reproduction`; :func:`write_outputs` writes the
figures (PNG), the claims table (Markdown and JSON) and the run summaries. Every number in the table is
computed here from a run, and ``tests/test_reproduce.py`` checks it against an independent computation.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from acrobot_mj.arm import paper_model
from acrobot_mj.controllers.paper import PAPER_ALPHA, HybridController, stabilizer_gain
from acrobot_mj.studies.metrics import settle_time
from acrobot_mj.arm.params import PAPER, PAPER_PRINTED, AcrobotParams
from acrobot_mj.sim.reference import ReferenceSolution, reference_swingup
from acrobot_mj.sim.runner import SimResult, atomic_write, simulate
from acrobot_mj.controllers.trajectory import PAPER_23, PAPER_26, Trajectory
from acrobot_mj.viz import figures
from acrobot_mj.viz.figures import figure_file
from acrobot_mj.viz.video import render_video
from acrobot_mj.viz.report_page import reproduction_page, write_page

__all__ = ["PAPER_K", "REF11_TIME", "REF11_TORQUE", "Claim", "Reproduction", "reproduce", "settle_time",
           "write_outputs"]

PAPER_K = (-323.2457, -134.7809, -138.2825, -66.1075)  #: (25) as printed
REF11_TIME = 7.0  #: swing-up time of the energy-based method of the paper's reference [11] [s]
REF11_TORQUE = 180.0  #: its peak torque [N m]
DURATION = 10.0  #: horizon of the paper-like runs [s]


@dataclass(frozen=True)
class Claim:
    """One quantitative claim of the paper beside what we measured.

    ``holds`` is True, False, or None (the claim has no pass/fail reading, e.g. a comparison we only report).
    """

    key: str
    where: str
    claim: str
    paper: str
    measured: str
    holds: bool | None
    values: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Reproduction:
    """Results of :func:`reproduce`: the runs, the scipy reference, the gains and the claims."""

    params: AcrobotParams
    run23: SimResult
    run26: SimResult
    controller23: HybridController
    controller26: HybridController
    reference26: ReferenceSolution
    K: np.ndarray
    K_printed_params: np.ndarray
    claims: list

    def claims_dict(self) -> dict:
        return {c.key: {"where": c.where, "claim": c.claim, "paper": c.paper, "measured": c.measured,
                        "holds": c.holds, "values": c.values} for c in self.claims}


def _fmt_holds(h: bool | None) -> str:
    return {True: "yes", False: "**no**", None: "n/a"}[h]


def _claims(params: AcrobotParams, K, K_printed, run23, c23, run26, c26, ref: ReferenceSolution) -> list:
    claims = []
    k_ok = bool(np.all(np.round(K, 4) == np.array(PAPER_K)))
    claims.append(Claim(
        "gain_K", "(25)", "pole placement at -3, -4, -5, -6 gives K",
        "[" + ", ".join(f"{x:.4f}" for x in PAPER_K) + "]",
        "[" + ", ".join(f"{x:.4f}" for x in K) + f"] (J1 = {params.J1:g}, g = {params.g:g}); with J1 = 0.083 as"
        f" printed: [" + ", ".join(f"{x:.4f}" for x in K_printed) + "]",
        k_ok, {"K": [float(x) for x in K], "K_printed_J1": [float(x) for x in K_printed],
               "max_abs_diff": float(np.max(np.abs(K - np.array(PAPER_K)))),
               "max_abs_diff_printed_J1": float(np.max(np.abs(K_printed - np.array(PAPER_K))))}))

    q2 = np.linspace(-math.pi, math.pi, 3601)
    zgrid = np.column_stack([np.zeros_like(q2), q2, np.zeros_like(q2), np.zeros_like(q2)])
    h2_min = float(paper_model.drift_and_input(zgrid, params)[1][:, 1].min())
    claims.append(Claim(
        "h2_positive", "Sec. 4.1", "h2 > 0: the tracking controller (16) has no singular value",
        "h2 > 0", f"min h2 over all q = {h2_min:.4f} 1/(kg m^2)", h2_min > 0, {"min_h2": h2_min}))

    tr = c26.trajectory
    s = math.sqrt(1 - tr.p1**2)
    q0_printed = tr.q2e - (tr.q2e - tr.q2s) * s
    q0 = float(tr.evaluate(0.0)[0])
    claims.append(Claim(
        "trajectory_start_angle", "(9), (12)", "q2bar(0) = q2s",
        "q2bar(0) = q2s = 0", f"{q0:.3g} rad with the corrected (9); {q0_printed:.4f} rad with (9) as printed",
        abs(q0 - tr.q2s) < 1e-12, {"q2bar0": q0, "q2bar0_printed": q0_printed}))
    v26, v23 = float(tr.evaluate(0.0)[1]), float(c23.trajectory.evaluate(0.0)[1])
    claims.append(Claim(
        "trajectory_start_velocity", "(12)", "the planned velocity is 0 at t = 0",
        "0 rad/s", f"{v26:.4f} rad/s for (26), {v23:.4f} rad/s for (23): (q2e - q2s)(p3 - p1 p2), 0 only if"
        " p3 = p1 p2", abs(v26) < 1e-9 and abs(v23) < 1e-9, {"v0_26": v26, "v0_23": v23}))

    log23 = run23.log
    t_elbow = settle_time(log23.t, log23.z[:, [1, 3]], [c23.trajectory.q2e, 0.0], [PAPER_ALPHA[1], PAPER_ALPHA[3]])
    claims.append(Claim(
        "p23_elbow_settles", "Sec. 5, Fig. 4", "with (23), (q2, q2dot) -> (-2 pi, 0) at about 2 s",
        "about 2 s", f"{t_elbow:.3f} s (|q2 + 2 pi| <= {PAPER_ALPHA[1]}, |q2dot| <= {PAPER_ALPHA[3]} from then on);"
        " 'about' read as within [1, 3] s" if t_elbow is not None else "never",
        t_elbow is not None and 1.0 <= t_elbow <= 3.0,
        {"elbow_settle_time": t_elbow}))
    q1_far = float(np.min(np.abs(np.fmod(log23.z[log23.t > 2.0, 0], 2 * math.pi))))
    claims.append(Claim(
        "p23_no_switch", "Sec. 5, Fig. 4", f"with (23), (13) never holds (the passive link never arrives)",
        "no switch", ("no switch" if not run23.summary.switched else f"switch at {run23.summary.switch_time:.3f} s")
        + f" in {DURATION:g} s; after 2 s |rem(q1, 2 pi)| >= {q1_far:.3f} rad", not run23.summary.switched,
        {"switched": run23.summary.switched, "min_q1_distance_after_2s": q1_far}))

    s26 = run26.summary
    claims.append(Claim(
        "p26_switch_time", "Sec. 5, Fig. 5", "with (26), (13) holds and the controller switches at about 4 s",
        "about 4 s", f"{s26.switch_time:.4f} s (MuJoCo RK4, 1 ms); 'about' read as within [3.5, 4.5] s"
        if s26.switched else "no switch",
        bool(s26.switched and 3.5 <= s26.switch_time <= 4.5),
        {"switch_time": s26.switch_time, "switch_state": list(c26.switch.state) if c26.switch else None}))
    err = float(np.max(np.abs(s26.final_error)))
    claims.append(Claim(
        "p26_balanced", "Sec. 5, Fig. 5", "with (26), (q1, q2, q1dot, q2dot) -> (0, -2 pi, 0, 0) and tau -> 0",
        "goal reached, tau -> 0", f"at {DURATION:g} s: max |wrapped error| = {err:.2e}, tau = {s26.final_torque[0]:.2e} N m",
        bool(s26.balanced and abs(s26.final_torque[0]) < 1e-3),
        {"final_error": list(s26.final_error), "final_torque": s26.final_torque[0], "balanced": s26.balanced}))
    claims.append(Claim(
        "p26_peak_torque", "Sec. 5", "peak torque higher than the 180 N m of the energy-based method [11]",
        f"> {REF11_TORQUE:g} N m (no number given)", f"{s26.peak_torque[0]:.1f} N m",
        s26.peak_torque[0] > REF11_TORQUE, {"peak_torque": s26.peak_torque[0]}))
    claims.append(Claim(
        "p26_faster_than_ref11", "Sec. 5", "the goal is reached much sooner than the 7 s of [11]",
        f"< {REF11_TIME:g} s", f"switch at {s26.switch_time:.2f} s" if s26.switched else "never",
        bool(s26.switched and s26.switch_time < REF11_TIME), {"switch_time": s26.switch_time}))

    pre = run26.log.t < min(ref.switch_time or np.inf, s26.switch_time or np.inf) - 1e-9
    dz = float(np.max(np.abs(run26.log.z[pre] - ref(run26.log.t[pre]))))
    dt = (s26.switch_time - ref.switch_time) if (s26.switched and ref.switch_time is not None) else None
    claims.append(Claim(
        "mujoco_vs_scipy", "Sec. 5", "the simulation is accurate (\"a high-precision solver and a small tolerance\")",
        "-", f"switch {s26.switch_time:.4f} s in MuJoCo vs {ref.switch_time:.4f} s in scipy DOP853"
        f" (difference {dt * 1e3:.2f} ms); max pre-switch state difference {dz:.1e}",
        None, {"mujoco_switch_time": s26.switch_time, "scipy_switch_time": ref.switch_time,
               "switch_time_difference": dt, "max_preswitch_state_difference": dz}))
    return claims


def reproduce(params: AcrobotParams = PAPER, *, check_mass_matrix: bool = False, progress: bool = False) -> Reproduction:
    """Run the paper's (23) and (26) in MuJoCo and (26) in scipy, and evaluate every claim."""
    c23 = HybridController(PAPER_23, params=params)
    c26 = HybridController(PAPER_26, params=params)
    run23 = simulate(c23, params, duration=DURATION, check_mass_matrix=check_mass_matrix, progress=progress)
    run26 = simulate(c26, params, duration=DURATION, check_mass_matrix=check_mass_matrix, progress=progress)
    ref = reference_swingup(HybridController(PAPER_26, params=params), params=params, t_end=DURATION)
    K = stabilizer_gain(params)
    K_printed = stabilizer_gain(PAPER_PRINTED)
    claims = _claims(params, K, K_printed, run23, c23, run26, c26, ref)
    return Reproduction(params, run23, run26, c23, c26, ref, K, K_printed, claims)


def claims_markdown(rep: Reproduction) -> str:
    """The claims table as Markdown."""
    rows = ["| claim | where | paper | measured (acrobot-mj) | holds |", "|---|---|---|---|---|"]
    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    for c in rep.claims:
        rows.append(f"| {cell(c.claim)} | {c.where} | {cell(c.paper)} | {cell(c.measured)} | {_fmt_holds(c.holds)} |")
    return "\n".join(rows) + "\n"


def _write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_text(text))


#: the files :func:`write_outputs` writes into its folder, by key (video and still only with ``video``; the report,
#: index.html, last: the page of everything else)
OUTPUTS = {"fig2": "fig2_planned_trajectory.png", "fig4": "fig4_response_p23.png", "fig5": "fig5_response_p26.png",
           "fig6": "fig6_endpoint_p26.png", "claims_md": "claims.md", "claims_json": "claims.json",
           "video": "swingup_p26.mp4", "still": "swingup_p26.png", "report": "index.html"}
OUTPUT_FILES = tuple(OUTPUTS.values())
#: the keys of :data:`OUTPUTS` that are figures (written in the format asked for; the still is a video frame, PNG)
FIGURES = ("fig2", "fig4", "fig5", "fig6")


def output_names(fmt: str = "png") -> dict[str, str]:
    """:data:`OUTPUTS` with the figures in format ``fmt`` (png, pdf or svg)."""
    return {k: (figure_file(Path(v).stem, fmt).name if k in FIGURES else v) for k, v in OUTPUTS.items()}


def write_outputs(rep: Reproduction, out_dir, *, video: bool = False, progress: bool = False,
                  command: str | None = None, fmt: str = "png") -> dict[str, Path]:
    """Write figures (in format ``fmt``: png, pdf or svg), claims (Markdown, JSON) and summaries into ``out_dir``,
    and last ``index.html``, one page of them all (:mod:`acrobot_mj.viz.report_page`) that names ``command`` as
    what made it; returns name -> path (the files of :func:`output_names`).

    With ``video``, also the MP4 of the (26) swing-up and, as the README's still, its frame at 0.5 s (the arm
    high in its first swing, the trail showing the endpoint's path up from the bottom). That needs an offscreen
    GL backend chosen before mujoco was imported (:func:`acrobot_mj.viz.gl.ensure_backend`).
    """
    names = output_names(fmt)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "fig2": figures.planned_trajectory_figure({"(23) p = (0.5, 4, 8)": PAPER_23, "(26) p = (0.5, 9, 5)": PAPER_26},
                                                  out / names["fig2"]),
        "fig4": figures.response_figure(rep.run23.log, out / names["fig4"],
                                        title="Fig. 4  Simulation with (23): p = (0.5, 4, 8)",
                                        switch_time=rep.run23.summary.switch_time),
        "fig5": figures.response_figure(rep.run26.log, out / names["fig5"],
                                        title="Fig. 5  Simulation with (26): p = (0.5, 9, 5)",
                                        switch_time=rep.run26.summary.switch_time),
        "fig6": figures.endpoint_figure(rep.run26.log, out / names["fig6"], params=rep.params,
                                        switch_time=rep.run26.summary.switch_time),
    }
    paths["claims_md"] = _write_text(out / names["claims_md"], claims_markdown(rep))
    summary = {
        "params": rep.params.as_dict(),
        "K": [float(x) for x in rep.K],
        "p23": rep.run23.summary.as_dict(),
        "p26": rep.run26.summary.as_dict(),
        "claims": rep.claims_dict(),
    }
    paths["claims_json"] = _write_text(out / names["claims_json"], json.dumps(summary, indent=2) + "\n")
    if video:
        still = out / names["still"]
        paths["video"] = render_video(rep.run26.log, out / names["video"], title="p = (0.5, 9, 5), (26)",
                                      params=rep.params, stills={still: 0.5}, progress=progress).path
        paths["still"] = still
    captions = {"fig2": "Fig. 2  The planned trajectories (9) of (23) and (26)",
                "fig4": "Fig. 4  Response with (23): the elbow settles, the passive link never arrives",
                "fig5": "Fig. 5  Response with (26): the switch (13), then the stabilizer (19)",
                "fig6": "Fig. 6  The endpoint's path with (26)"}
    s26 = rep.run26.summary
    summary = (f"(26) switches at {s26.switch_time:.3f} s with a peak torque of {s26.peak_torque[0]:.1f} N m."
               if s26.switched else "(26) never switches.")
    page = reproduction_page(rep.claims, {c: (paths[k], c.split("  ")[0]) for k, c in captions.items()},
                             video=paths.get("video"), poster=paths.get("still"), summary=summary,
                             command=command or "acrobot_mj.studies.reproduce.write_outputs (Python)")
    paths["report"] = write_page(out / OUTPUTS["report"], page)
    return paths
