"""What the parallel run of scripts/test.sh (pytest-xdist, --dist loadgroup) relies on: the numba warm-up covers
every cached kernel of the package, and tests that read one README run are in one group (one worker)."""

import importlib
import importlib.util
import pkgutil
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest
from numba.core import event

import acrobot_mj
from acrobot_mj._jit import jitable
import numba_warmup
import test_bench
import test_readme

WARMUP = Path(numba_warmup.__file__)


def _listed(*tables) -> set[str]:
    return {f"{m}.{n}" for table in tables for m, names in table.items() for n in names}


def test_every_cached_kernel_of_the_package_is_warmed_up_or_a_callee_of_one():
    found = set()
    for info in pkgutil.walk_packages(acrobot_mj.__path__, "acrobot_mj."):
        if not info.name.endswith("__main__"):
            module = importlib.import_module(info.name)
            found |= {f"{info.name}.{name}" for name in numba_warmup.cached_kernels(module)}
    assert len(found) >= 10
    parts = [_listed(p) for p in numba_warmup.PARTS]
    assert not set.intersection(*parts), "a kernel in two parts would be compiled twice at once"
    assert found == _listed(*numba_warmup.PARTS, numba_warmup.CALLEES)


def test_the_cached_kernel_scan_sees_only_disk_cached_functions(tmp_path):
    """The check above can fail: numba functions with cache=True defined in the module are counted (a cfunc too),
    one without it or imported from elsewhere is not."""
    (tmp_path / "probe_kernels.py").write_text(
        "import numba\nfrom acrobot_mj.studies.search.evaluator import _batch\n"
        "@numba.njit(cache=True)\ndef a(x):\n    return x\n\n"
        "@numba.cfunc('float64(float64)', cache=True)\ndef c(x):\n    return x\n\n"
        "@numba.njit\ndef b(x):\n    return x\n")
    spec = importlib.util.spec_from_file_location("probe_kernels", tmp_path / "probe_kernels.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert numba_warmup.cached_kernels(module) == {"a", "c"}


def test_a_module_whose_import_compiles_a_kernel_is_imported_by_its_part_only():
    """A cached cfunc compiles when its module is imported: every such module of PARTS is listed with its part in
    IMPORTED_BY, and a part process that imported one of another part fails (here: this process has it)."""
    cfunc_modules = {module: part for part, table in enumerate(numba_warmup.PARTS) for module, names in table.items()
                     if any(not hasattr(getattr(importlib.import_module(module), n), "signatures") for n in names)}
    assert cfunc_modules == numba_warmup.IMPORTED_BY and cfunc_modules
    for module, part in cfunc_modules.items():
        assert module in numba_warmup.compiled_twice(part + 1) and module not in numba_warmup.compiled_twice(part)


@pytest.mark.parametrize("part", range(len(numba_warmup.RUNS)))
def test_each_warm_up_part_compiles_its_kernels(part):
    """`python tests/numba_warmup.py PART` (what conftest runs before the workers start) exits 0 only when every
    kernel of the part has a compiled or loaded signature. In a parallel run, that run of it is the one checked
    (conftest passes its outcome to the workers); otherwise it runs here."""
    from conftest import warmup_result

    result = warmup_result(part)
    if result is None:
        run = subprocess.run([sys.executable, str(WARMUP), str(part)], capture_output=True, text=True, timeout=900)
        result = run.returncode, run.stdout + run.stderr
    assert result[0] == 0, result[1][-2000:]


@jitable
def _halve(x):
    return 1.0 / x if x == 0.0 else 0.5 * x


@jitable
def _halve_called(x):
    return _halve(x) + 1.0


@jitable(inline=True)
def _halve_inlined(x):
    return _halve(x) - 1.0


def _compiled(*calls) -> list[str]:
    """The names of the functions numba compiles while making ``calls`` (zero-argument callables)."""
    with event.install_recorder("numba:compile") as rec:
        for call in calls:
            call()
    return [e.data["dispatcher"].py_func.__name__ for _, e in rec.buffer if e.is_start]


def test_a_jitable_is_compiled_once_per_argument_types_and_error_model():
    """Compile time (acrobot_mj._jit): a kernel called from an @njit and from another @jitable is compiled once;
    an inlined one is typed for its callers only (no code of its own). The flags a callee takes from its caller
    still count: under error_model='python' the division by zero is an error, under 'numpy' it is inf."""
    numpy_model = numba.njit(error_model="numpy")(lambda x: _halve(x) + _halve_called(x) + _halve_inlined(x))
    python_model = numba.njit(error_model="python")(lambda x: _halve(x))
    assert sorted(_compiled(lambda: numpy_model(4.0))) == sorted(["<lambda>", "_halve", "_halve_called"])
    assert numpy_model(4.0) == 2.0 + 3.0 + 1.0 and np.isinf(numpy_model(0.0))
    assert _compiled(lambda: python_model(4.0)) == ["<lambda>", "_halve"]
    with pytest.raises(ZeroDivisionError):
        python_model(0.0)


def _group(item_marks) -> set[str]:
    return {m.args[0] for m in item_marks if m.name == "xdist_group"}


def test_tests_reading_one_readme_run_are_in_its_group():
    """The README's bench command and test_bench's smoke test read one run; so do `bash scripts/run.sh` and the
    command it execs. Each pair is one xdist group, and every command's group names the line of the run it reads."""
    params = {p.values[0].partition(" #")[0].strip(): _group(p.marks) for p in test_readme._command_params(
        test_readme._COMMANDS)}
    assert test_bench.README_BENCH is not None
    bench_group = _group(test_bench.test_bench_json_smoke.pytestmark)
    assert bench_group == params[test_bench.README_BENCH.partition(" #")[0].strip()] and len(bench_group) == 1
    reproduce = test_readme.run_sh_command()
    assert params[reproduce] == params["bash scripts/run.sh"] and len(params[reproduce]) == 1
    assert len({g for gs in params.values() for g in gs}) == len(params) - 1  # distinct runs, distinct groups


def test_the_installed_xdist_runs_each_group_on_one_worker(tmp_path):
    """The groups are kept by the pytest-xdist that is installed, under the installed pytest: 3.8 and older set
    the group as a suffix of ``item._nodeid``, which pytest 9 no longer reads, so every group was spread over the
    workers (and each worker made its own copy of a README run). A throw-away suite of two groups of six tests and
    six ungrouped ones, on two workers: every test of a group reports the same worker."""
    (tmp_path / "test_groups.py").write_text(
        "import os, time\nimport pytest\n"
        "@pytest.mark.parametrize('group, i', [pytest.param(g, i, marks=pytest.mark.xdist_group(g))\n"
        "                                      for g in 'ab' for i in range(6)])\n"
        "def test_grouped(group, i):\n"
        "    time.sleep(0.02)\n"
        "    print('ran', group, os.environ['PYTEST_XDIST_WORKER'])\n"
        "@pytest.mark.parametrize('i', range(6))\n"
        "def test_free(i):\n"
        "    time.sleep(0.02)\n")
    run = subprocess.run([sys.executable, "-m", "pytest", "-n", "2", "--dist", "loadgroup", "-p", "no:cacheprovider",
                          "-q", "-rA", "-o", "addopts=", "--rootdir", str(tmp_path), str(tmp_path)],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    workers = {}
    for line in run.stdout.splitlines():
        if line.startswith("ran "):
            _, group, worker = line.split()
            workers.setdefault(group, set()).add(worker)
    assert sum(line.startswith("ran ") for line in run.stdout.splitlines()) == 12
    assert set(workers) == {"a", "b"} and all(len(w) == 1 for w in workers.values()), workers
