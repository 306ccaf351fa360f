"""Every figure the package writes: the file formats, the wrapped angles, the robustness heatmaps' data."""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from acrobot_mj import ParameterError
from acrobot_mj.sim.logfile import log_columns
from acrobot_mj.sim.runner import SimLog
from acrobot_mj.studies.robustness.cases import CATEGORIES
from acrobot_mj.studies.robustness.report import load_results, write_figures
from acrobot_mj.studies.robustness.scores import BenchmarkResult
from acrobot_mj.studies.robustness.setup import MODEL_VARIABLES
from acrobot_mj.viz.robustness_figures import heatmap_data, robustness_figure
from acrobot_mj.viz import figures, robustness_figures
from acrobot_mj.viz.style import FIGURE_FORMATS

REPO = Path(__file__).resolve().parents[1]
ROBUSTNESS_JSON = REPO / "docs" / "robustness" / "robustness.json"

#: the first bytes of a file of each format
MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF-", "svg": b"<?xml"}


def assert_format(path, fmt):
    """``path`` ends in .fmt and its content is a file of that format."""
    path = Path(path)
    data = path.read_bytes()
    assert path.suffix == "." + fmt and data.startswith(MAGIC[fmt]), (path, data[:16])
    if fmt == "svg":
        assert b"<svg" in data[:2000] and data.rstrip().endswith(b"</svg>")
    if fmt == "pdf":
        assert data.rstrip().endswith(b"%%EOF")
    assert not list(path.parent.glob(".*.part"))  # written atomically: no temporary file left


def synthetic_log(n=400):
    """A log whose angles turn several times (q1 from pi over 4 turns, q2 back one turn)."""
    t = np.linspace(0.0, 4.0, n)
    z = np.column_stack([math.pi + 2 * math.pi * t, -math.pi / 2 * t, 2 * math.pi * np.ones(n), -np.ones(n)])
    return SimLog(t, z, 100 * np.sin(3 * t)[:, None], (t > 3).astype(int), np.full((n, 1, 3), np.nan),
                  ("swing-up", "balance"), log_columns(2, (1,), commanded=False))


def test_the_formats_are_png_pdf_svg_and_others_are_refused():
    assert FIGURE_FORMATS == ("png", "pdf", "svg") and figures.DEFAULT_FORMAT == "png"
    assert figures.figure_file("a/search_map_p1_0.5", "svg") == Path("a/search_map_p1_0.5.svg")
    for bad in ("jpg", "PNG", "", "eps"):
        with pytest.raises(ParameterError, match="unknown figure format .*; allowed: png, pdf, svg"):
            figures.check_format(bad)


@pytest.mark.parametrize("fmt", FIGURE_FORMATS)
def test_paper_figures_in_every_format(tmp_path, fmt):
    from acrobot_mj.controllers.trajectory import PAPER_23, PAPER_26

    log = synthetic_log()
    assert_format(figures.response_figure(log, tmp_path / f"r.{fmt}", title="t", switch_time=3.0), fmt)
    assert_format(figures.endpoint_figure(log, tmp_path / f"e.{fmt}", switch_time=3.0), fmt)
    assert_format(figures.planned_trajectory_figure({"23": PAPER_23, "26": PAPER_26}, tmp_path / f"p.{fmt}"), fmt)


def test_a_figure_of_an_unknown_suffix_is_refused_and_nothing_written(tmp_path):
    with pytest.raises(ParameterError, match="unknown figure format 'jpg'"):
        figures.response_figure(synthetic_log(), tmp_path / "r.jpg", title="t")
    assert not list(tmp_path.iterdir())


def test_upright_distance_is_the_wrapped_angle_with_breaks_at_the_jumps():
    rng = np.random.default_rng(0)
    t = np.arange(2000) * 1e-3
    q = np.cumsum(rng.normal(0.0, 0.3, t.size)) + 40.0  # wanders over many turns
    tb, d = figures.upright_distance(t, q)
    keep = ~np.isnan(d)
    assert np.all(np.isnan(tb) == ~keep) and np.array_equal(tb[keep], t)
    # independent reference: the distance to the nearest multiple of 2 pi
    ref = q - 2 * np.pi * np.round(q / (2 * np.pi))
    np.testing.assert_allclose(d[keep], ref, atol=1e-12)
    assert np.all(d[keep] > -np.pi) and np.all(d[keep] <= np.pi)
    # a break (NaN) exactly where the wrapped angle jumps, and nowhere else
    jumps = np.sum(np.abs(np.diff(ref)) > np.pi)
    assert jumps > 3 and np.sum(~keep) == jumps
    assert np.nanmax(np.abs(np.diff(d))) < np.pi


def test_angles_are_labelled_in_multiples_of_pi():
    plt = figures.load_pyplot()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [-2 * np.pi, 1.6 * np.pi])
    figures.pi_axis(ax.yaxis, step=0.5)
    fig.canvas.draw()
    ticks = {round(v / np.pi, 6): lab.get_text() for v, lab in zip(ax.get_yticks(), ax.get_yticklabels())}
    assert ticks[-2.0] == r"$-2\pi$" and ticks[-0.5] == r"$-\pi/2$" and ticks[0.0] == "0"
    assert ticks[1.0] == r"$\pi$" and ticks[1.5] == r"$3\pi/2$"
    plt.close(fig)


def test_one_legend_per_figure_below_the_axes():
    plt = figures.load_pyplot()
    fig, axes = plt.subplots(2, 1)
    for ax in axes:
        ax.plot([0, 1], [0, 1], label="paper")
        ax.plot([0, 1], [1, 0], label="spong")
    fig.tight_layout()
    figures.figure_legend(fig, axes)
    assert [ax.get_legend() for ax in axes] == [None, None] and len(fig.legends) == 1
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["paper", "spong"]
    fig.canvas.draw()
    box = fig.legends[0].get_window_extent()
    assert all(box.y1 <= ax.get_window_extent().y0 for ax in axes)  # off the data
    plt.close(fig)


# --- robustness ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def committed():
    """The committed robustness.json as plain JSON (the independent reading) and as results."""
    return json.loads(ROBUSTNESS_JSON.read_text()), load_results(ROBUSTNESS_JSON)


def test_heatmap_data_are_the_json_success_fractions(committed):
    data, results = committed
    controllers = list(data["controllers"])
    for category in CATEGORIES:
        names, columns, values = heatmap_data(results, category)
        assert names == controllers and values.shape == (len(controllers), len(columns))
        for i, name in enumerate(controllers):
            curves = data["controllers"][name]["categories"][category]["curves"]
            if category == "model":
                assert columns == list(MODEL_VARIABLES)
                expected = [sum(curves[v]["success"]) / len(curves[v]["success"]) for v in columns]
            else:
                assert columns == curves[""]["values"]
                expected = curves[""]["success"]
            np.testing.assert_allclose(values[i], expected, rtol=0, atol=1e-15)
    for variable in MODEL_VARIABLES:
        names, columns, values = heatmap_data(results, "model", variable=variable)
        for i, name in enumerate(controllers):
            curve = data["controllers"][name]["categories"]["model"]["curves"][variable]
            assert columns == curve["values"] and list(values[i]) == curve["success"]
    _, _, strict = heatmap_data(results, "delay", strict=True)
    assert list(strict[0]) == data["controllers"][controllers[0]]["categories"]["delay"]["curves"][""]["strict"]


def test_heatmap_data_refuses_what_is_not_there(committed):
    _, results = committed
    with pytest.raises(ParameterError, match="no variable 'm3'"):
        heatmap_data(results, "model", variable="m3")
    with pytest.raises(ParameterError, match="no results for category 'delay'"):
        heatmap_data({}, "delay")


def test_the_heatmap_draws_the_data_it_is_given(committed, monkeypatch):
    """The arrays robustness_figure passes to imshow are heatmap_data's, panel by panel."""
    _, results = committed
    shown = []
    real = robustness_figures._heatmap

    def spy(ax, names, columns, values, **kw):
        image = real(ax, names, columns, values, **kw)
        shown.append(np.asarray(image.get_array()))
        return image

    monkeypatch.setattr(robustness_figures, "_heatmap", spy)
    monkeypatch.setattr(robustness_figures, "save_figure", lambda fig, path: figures.load_pyplot().close(fig))
    robustness_figure(results, "unused.png", categories=CATEGORIES)
    assert len(shown) == len(CATEGORIES)
    for array, category in zip(shown, CATEGORIES):
        np.testing.assert_array_equal(array, heatmap_data(results, category)[2])


def test_robustness_replot_from_the_json(tmp_path, main_cli):
    fmt = "svg"
    source = ROBUSTNESS_JSON.parent / "seed1" / "robustness.json"
    shutil.copy(source, tmp_path / "robustness.json")
    rc, out, err = main_cli("robustness", "--replot", str(tmp_path), "--format", fmt)
    assert rc == 0 and err == "", err
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == sorted(["robustness.json", f"robustness.{fmt}", f"robustness_model.{fmt}"])
    assert out.split() == ["wrote", str(tmp_path / f"robustness.{fmt}"), "wrote",
                           str(tmp_path / f"robustness_model.{fmt}")]
    for name in files[1:]:
        assert_format(tmp_path / name, fmt)
    assert (tmp_path / "robustness.json").read_bytes() == source.read_bytes()  # read, not rewritten


@pytest.mark.parametrize("fmt", FIGURE_FORMATS)
def test_robustness_figures_in_every_format(committed, tmp_path, fmt):
    """Two controllers, the delay category and three of the model category's quantities: both figures, one row
    of the detailed one (matplotlib's layout of the nine panels of all quantities is most of the time)."""
    import dataclasses

    _, results = committed
    some = {n: BenchmarkResult(n, {"delay": r.categories["delay"], "model": dataclasses.replace(
                r.categories["model"], curves=dict(list(r.categories["model"].curves.items())[:3]))},
                               r.overall, r.strict_overall)
            for n, r in list(results.items())[:2]}
    paths = write_figures(some, tmp_path, fmt=fmt)
    assert set(paths) == {"figure", "model_figure"}
    for path in paths.values():
        assert_format(path, fmt)


def test_robustness_replot_refuses_a_folder_without_its_json(tmp_path, main_cli):
    rc, out, err = main_cli("robustness", "--replot", str(tmp_path))
    assert rc == 2 and err.count("\n") == 1 and "no robustness.json in" in err
    assert not list(tmp_path.iterdir())
    (tmp_path / "robustness.json").write_text("{}")
    rc, out, err = main_cli("robustness", "--replot", str(tmp_path))
    assert rc == 2 and err.count("\n") == 1 and "is not a robustness.json" in err


# --- command line -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [["reproduce"], ["compare"], ["robustness"], ["search", "map"],
                                     ["search", "optimize"]])
def test_every_figure_command_refuses_a_bad_format_in_one_line(tmp_path, command, main_cli):
    rc, out, err = main_cli(*command, "--format", "jpg", "--out-dir", "o", cwd=tmp_path)
    assert rc == 2 and out == "" and err.count("\n") == 1, err
    assert "argument --format: invalid choice: 'jpg' (choose from 'png', 'pdf', 'svg')" in err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("fmt", ["svg", "pdf"])
def test_search_map_and_pareto_front_in_the_format_asked_for(tmp_path, fmt):
    from acrobot_mj.studies import search
    from acrobot_mj.viz.search_figures import pareto_figure

    csv_path, fig_path = search.map_paths(0.5, tmp_path, fmt=fmt)
    base = search.paper_candidates([0.5, 1.0, 1.0])[0]
    rep = search.run_map("paper", base, 2, "p2", "p3", [8.0, 9.0], [4.0, 5.0], csv_path=csv_path, png_path=fig_path,
                         paper=True)
    assert_format(rep["png"], fmt)
    assert Path(rep["png"]).name == f"search_map_p1_0.5.{fmt}"
    ev = search.evaluate("paper", search.paper_candidates([[0.5, 9.0, 5.0], [0.5, 4.0, 8.0], list(search.BEST_KNOWN)]))
    assert ev.switched[0] and ev.switched[2]
    front = [dict(ev.row(i, flat=True), agrees=bool(i)) for i in (2, 0)]
    ok = ev.switched
    path = pareto_figure(ev.switch_time[ok], ev.peak_torque[ok, 0], front, ev.row(2, flat=True),
                         (ev.switch_time[0], ev.peak_torque[0, 0]), tmp_path / f"pareto_front.{fmt}", max_torque=180.0,
                         threshold=search.MARGIN_THRESHOLD)
    assert_format(path, fmt)


# --- comparison ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    from acrobot_mj.studies.compare import compare, write_outputs

    runs = compare(["paper", "spong"], starts=1, duration=8.0, timesteps=(1e-3,), reference=False, exact=False)
    out = tmp_path_factory.mktemp("compare")
    return runs, write_outputs(runs, out, video=False, fmt="svg"), out


@pytest.mark.xdist_group("figures-compared")  # shares the module fixture's run: one worker
def test_the_overlay_plots_wrapped_angles(compared):
    from acrobot_mj.studies.compare import overlay_data

    runs, paths, _ = compared
    assert_format(paths["overlay"], "svg")
    assert paths["overlay"].name == "compare_overlay.svg"
    spins = max(np.max(np.abs(r.result.log.z[:, 0])) for r in runs)
    assert spins > 1.5 * np.pi  # unwrapped, q1 leaves (-pi, pi]: the wrapping is tested
    for d, r in zip(overlay_data(runs), runs):
        for key in ("q1", "q2"):
            assert np.nanmax(np.abs(d[key])) <= np.pi and np.nanmin(d[key]) > -np.pi
        assert d["t1"].shape == d["q1"].shape and np.array_equal(d["tau"], r.result.log.tau[:, 0])


@pytest.mark.xdist_group("figures-compared")  # shares the module fixture's run: one worker
def test_compare_replot_reruns_the_runs_of_its_json(compared, tmp_path, main_cli):
    from acrobot_mj.studies.compare import rerun_shown
    from acrobot_mj.studies.metrics import all_metrics

    runs, paths, out = compared
    again = rerun_shown(paths["table_json"])
    for r, a in zip(runs, again):
        assert (a.spec, a.starts) == (r.spec, r.starts)
        np.testing.assert_array_equal(a.result.log.z, r.result.log.z)
        assert all_metrics(a.result.log) == r.metrics[0]
    shutil.copy(paths["table_json"], tmp_path / "compare.json")
    rc, stdout, err = main_cli("compare", "--replot", str(tmp_path), "--format", "pdf")
    assert rc == 0 and stdout == f"wrote {tmp_path / 'compare_overlay.pdf'}\n", err
    assert_format(tmp_path / "compare_overlay.pdf", "pdf")
    rc, stdout, err = main_cli("compare", "--replot", str(tmp_path / "none"))
    assert rc == 2 and err.count("\n") == 1 and "no compare.json in" in err


def _seed1():
    return json.loads((ROBUSTNESS_JSON.parent / "seed1" / "robustness.json").read_text())


def _first_curve(data):
    category = next(iter(next(iter(data["controllers"].values()))["categories"].values()))
    return next(iter(category["curves"].values()))


def _hostile_robustness_jsons():
    """name -> the bytes of a robustness.json that cannot be drawn."""
    cases = {"controllers-a-number": json.dumps({"controllers": 5}), "no-controllers": json.dumps({"controllers": {}}),
             "truncated-file": json.dumps(_seed1())[:5000], "empty-file": "", "not-utf-8": "\xff\xfe{}".encode("latin-1"),
             "nested-deep": "[" * 100_000 + "]" * 100_000}
    for name, change in {
            "truncated-curve": lambda c: c["success"].pop(),
            "empty-curve": lambda c: (c["values"].clear(), c["success"].clear(), c["strict"].clear()),
            "string-in-curve": lambda c: c["success"].__setitem__(0, "1"),
            "string-value": lambda c: c["values"].__setitem__(0, "0.75"),
            "success-above-1": lambda c: c["success"].__setitem__(0, 7.0),
            "curve-a-list": lambda c: c.clear() or c.update({"values": 1, "success": [], "strict": []}),
    }.items():
        data = _seed1()
        change(_first_curve(data))
        cases[name] = json.dumps(data)
    data = _seed1()
    for category in next(iter(data["controllers"].values()))["categories"].values():
        category["curves"] = {}
    cases["no-curves"] = json.dumps(data)
    data = _seed1()
    list(next(iter(data["controllers"].values()))["categories"].values())[-1]["score"] = "0.5"
    cases["score-a-string"] = json.dumps(data)
    data = json.loads(ROBUSTNESS_JSON.read_text())  # several controllers: the second's levels differ from the first's
    curve = _first_curve({"controllers": dict(list(data["controllers"].items())[1:])})
    for key in ("values", "success", "strict"):
        curve[key].pop()
    cases["levels-differ-between-controllers"] = json.dumps(data)
    return {k: v if isinstance(v, bytes) else v.encode() for k, v in cases.items()}


HOSTILE_ROBUSTNESS = _hostile_robustness_jsons()


#: the cases run with the console script as a fresh process (the others run ``main`` here, conftest's ``main_cli``):
#: a recursion as deep as the interpreter allows, and a file cut short
IN_A_PROCESS = ("nested-deep", "truncated-file")


@pytest.mark.parametrize("name", HOSTILE_ROBUSTNESS)
def test_robustness_replot_refuses_a_json_it_cannot_draw_in_one_line(tmp_path, name, main_cli):
    from test_cli import cli

    (tmp_path / "robustness.json").write_bytes(HOSTILE_ROBUSTNESS[name])
    run = cli if name in IN_A_PROCESS else main_cli
    rc, out, err = run("robustness", "--replot", tmp_path, cwd=tmp_path)
    assert rc == 2 and out == "" and "Traceback" not in err, err[-2000:]
    assert len(err.strip().splitlines()) == 1 and "robustness.json" in err and len(err) < 500
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robustness.json"]  # no figure drawn
