"""What a robustness benchmark writes and reads: the Markdown table (:func:`score_table`), ``robustness.json``
(:func:`write_outputs`, :func:`read_json`, :func:`load_results`) and its figures (:func:`write_figures`, drawn by
:mod:`acrobot_mj.viz.robustness_figures`).
"""

from __future__ import annotations

import math

from acrobot_mj.errors import ParameterError
from acrobot_mj.files import atomic_write
from acrobot_mj.viz.figures import figure_file, check_format
from acrobot_mj.viz.robustness_figures import model_figure, robustness_figure
from acrobot_mj.studies.robustness.cases import CATEGORIES
from acrobot_mj.studies.robustness.scores import BenchmarkResult, CategoryScore

__all__ = ["score_table", "write_outputs", "write_figures", "output_paths", "read_json", "load_results", "replot"]


def score_table(results: dict[str, BenchmarkResult]) -> str:
    """A Markdown table: one row per controller, one column per category, then the overall score."""
    names = list(results)
    cats = list(results[names[0]].categories)
    head = ("| controller | " + " | ".join(CATEGORIES[c].label for c in cats)
            + " | overall | overall (box (13)) | peak torque of the successes [N m] (median / max) |")
    sep = "|---" * (len(cats) + 4) + "|"
    rows = [f"| {n} | " + " | ".join(f"{results[n].categories[c].score:.3f}" for c in cats)
            + f" | **{results[n].overall:.3f}** | {results[n].strict_overall:.3f} |"
            + (" {:.0f} / {:.0f} |".format(*results[n].peak_torque) if results[n].peak_torque[0] is not None
               else " - |") for n in names]
    return "\n".join([head, sep, *rows])


def write_outputs(results: dict[str, BenchmarkResult], out_dir, *, fmt: str = "png") -> dict:
    """Write ``robustness.json``, ``robustness.md`` and the figures of :func:`write_figures` (format ``fmt``: png,
    pdf or svg) into out_dir; returns name -> path."""
    import json

    payload = {"settings": next(iter(results.values())).settings,
               "controllers": {n: r.as_dict() for n, r in results.items()}}

    def write_json(tmp):
        tmp.write_text(json.dumps(payload, indent=1, allow_nan=False))

    def write_md(tmp):
        tmp.write_text(score_table(results) + "\n")

    files = output_paths(out_dir, next(iter(results.values())).categories, fmt=fmt)
    paths = {"json": atomic_write(files["json"], write_json), "markdown": atomic_write(files["markdown"], write_md)}
    return paths | write_figures(results, out_dir, fmt=fmt)


def write_figures(results: dict[str, BenchmarkResult], out_dir, *, fmt: str = "png") -> dict:
    """Write ``robustness.<fmt>`` (:func:`robustness_figure`) and, with the model category,
    ``robustness_model.<fmt>`` (:func:`model_figure`) into ``out_dir``; returns name -> path."""
    files = output_paths(out_dir, next(iter(results.values())).categories, fmt=fmt)
    paths = {"figure": robustness_figure(results, files["figure"], categories=CATEGORIES)}
    if "model_figure" in files:
        paths["model_figure"] = model_figure(results, files["model_figure"])
    return paths


def output_paths(out_dir, categories, *, fmt: str = "png") -> dict:
    """The files :func:`write_outputs` writes into ``out_dir``: json, markdown, the figure of every category and,
    with the model category, its detailed figure."""
    from pathlib import Path

    out = Path(out_dir)
    files = {"json": out / "robustness.json", "markdown": out / "robustness.md",
             "figure": figure_file(out / "robustness", fmt)}
    if "model" in categories:
        files["model_figure"] = figure_file(out / "robustness_model", fmt)
    return files


def _check_json(data) -> None:
    """Raise ValueError("WHERE: what is wrong") unless ``data`` is the layout :func:`write_outputs` writes, with
    finite scores in [0, 1] and, per category, the same curves (variables and level values) for every controller."""
    def number(where, x, lo=-math.inf, hi=math.inf):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not lo <= x <= hi:
            span = "a finite number" if lo == -math.inf else f"a number from {lo:g} to {hi:g}"
            raise ValueError(f"{where} must be {span}, got {str(x)[:40]!r}")

    def table(where, x):
        if not isinstance(x, dict):
            raise ValueError(f"{where}: missing" if x is None else f"{where} must be an object, got {type(x).__name__}")
        return x

    controllers = table("controllers", table("the file", data).get("controllers"))
    if not controllers:
        raise ValueError("controllers: no controller")
    first: dict = {}
    for name, r in controllers.items():
        table(name, r)
        for key in ("overall", "strict_overall"):
            number(f"{name}: {key}", r.get(key), 0.0, 1.0)
        for c, v in table(f"{name}: categories", r.get("categories")).items():
            where = f"{name}: {c}"
            if c not in CATEGORIES:
                raise ValueError(f"{where}: unknown category; known: {', '.join(CATEGORIES)}")
            for key in ("score", "strict_score"):
                number(f"{where}: {key}", table(where, v).get(key), 0.0, 1.0)
            if isinstance(v.get("runs"), bool) or not isinstance(v.get("runs"), int) or v["runs"] < 1:
                raise ValueError(f"{where}: runs must be a whole number >= 1, got {str(v.get('runs'))[:40]!r}")
            peak = v.get("peak_torque")
            if not isinstance(peak, list) or len(peak) != 2:
                raise ValueError(f"{where}: peak_torque must be [median, max] [N m] or [null, null]")
            for x in peak:
                if x is not None:
                    number(f"{where}: peak_torque", x)
            curves = table(f"{where}: curves", v.get("curves"))
            if not curves or (c != "model" and "" not in curves):
                raise ValueError(f"{where}: curves: no curve")
            for var, curve in curves.items():
                cw = f"{where}: curve {var!r}" if var else f"{where}: curve"
                levels = None
                for key in ("values", "success", "strict"):
                    xs = table(cw, curve).get(key)
                    if not isinstance(xs, list) or not xs:
                        raise ValueError(f"{cw}: {key} must be a non-empty list of numbers")
                    if levels is not None and len(xs) != levels:
                        raise ValueError(f"{cw}: {key} has {len(xs)} entries, values {levels}")
                    levels = len(xs)
                    for x in xs:
                        number(f"{cw}: {key}", x, *((0.0, 1.0) if key != "values" else ()))
            shape = {var: curve["values"] for var, curve in curves.items()}
            if first.setdefault(c, shape) != shape:
                raise ValueError(f"{where}: its curves' levels differ from those of the first controller with"
                                 " this category; one figure draws controllers run on the same levels")


def read_json(path) -> dict:
    """The content of a robustness.json written by :func:`write_outputs`; anything else (not UTF-8, not JSON,
    another layout, a score that is not a number in [0, 1], curves that cannot be drawn) raises ParameterError
    naming the file and the entry at fault."""
    import json
    from pathlib import Path

    try:
        data = json.loads(Path(path).read_bytes().decode("utf-8"))
        _check_json(data)
    except RecursionError:
        raise ParameterError(f"{str(path)!r} is not a robustness.json: nested too deeply") from None
    except ValueError as exc:  # not UTF-8, not JSON, or not the layout
        what = f"not JSON ({exc.msg} at line {exc.lineno})" if isinstance(exc, json.JSONDecodeError) else (
            "not UTF-8 text" if isinstance(exc, UnicodeDecodeError) else str(exc))
        raise ParameterError(f"{str(path)!r} is not a robustness.json of acrobot-mj robustness: {what}") from None
    return data


def load_results(path) -> dict[str, BenchmarkResult]:
    """The results in a robustness.json (:func:`read_json`): scores, curves and the peak torques' median and max;
    not each success's peak."""
    data = read_json(path)
    out = {}
    for name, r in data["controllers"].items():
        cats = {c: CategoryScore(c, v["score"], v["strict_score"], v["curves"], v["runs"], tuple(v["peak_torque"]))
                for c, v in r["categories"].items()}
        out[name] = BenchmarkResult(name, cats, r["overall"], r["strict_overall"], data.get("settings", {}))
    return out


def replot(folder, *, fmt: str = "png", out_dir=None) -> dict:
    """Redraw the figures of the robustness.json in ``folder`` (:func:`write_figures`) into ``out_dir`` (default
    ``folder``) in format ``fmt``, without running anything; returns name -> path.

    Raises:
      ParameterError: ``folder`` holds no robustness.json, or one that :func:`load_results` refuses.
    """
    from pathlib import Path

    check_format(fmt)
    source = Path(folder) / "robustness.json"
    if not source.is_file():
        raise ParameterError(f"no robustness.json in {str(folder)!r}; give the --out-dir of a robustness run")
    return write_figures(load_results(source), out_dir or folder, fmt=fmt)
