"""python-control's designs kept on disk (acrobot_mj.controllers.designs): the stored arrays are python-control's,
bit for bit; a process with the designs stored does not import python-control."""

import os
import subprocess
import sys

import control
import numpy as np
import pytest

from acrobot_mj.controllers import designs


def _systems(seed, count=5, n=4, m=1):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.normal(size=(n, n)), rng.normal(size=(n, m))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(designs.CACHE_VARIABLE, str(tmp_path))
    return tmp_path / "designs"


def test_placed_gains_are_python_controls_whether_designed_or_read_back(cache):
    poles = np.array([-1.0, -2.0, -3.0 + 1j, -3.0 - 1j])
    for A, B in _systems(1):
        want = np.asarray(control.place(A, B, poles), dtype=float)
        first = designs.place(A, B, poles)
        files = sorted(cache.iterdir())
        again = designs.place(A, B, poles)
        assert sorted(cache.iterdir()) == files  # read back, nothing new written
        for got in (first, again):
            assert got.dtype == np.float64 and got.shape == want.shape and np.array_equal(got, want)
    assert len(list(cache.iterdir())) == 5  # one file per system


def test_lqr_designs_are_python_controls_whether_designed_or_read_back(cache):
    Q, R = np.diag([10.0, 10.0, 1.0, 1.0]), np.array([[1.0]])
    for A, B in _systems(2):
        want = control.lqr(A, B, Q, R)
        for got in (designs.lqr(A, B, Q, R), designs.lqr(A, B, Q, R)):
            for g, w in zip(got, want):
                assert np.array_equal(g, np.asarray(w))
    designs.lqr(A, B, Q, 2 * R)  # another weight: another design
    assert len(list(cache.iterdir())) == 6


def test_an_unreadable_stored_design_is_designed_again(cache):
    A, B = next(_systems(3))
    poles = [-1.0, -2.0, -3.0, -4.0]
    designs.place(A, B, poles)
    (path,) = cache.iterdir()
    path.write_bytes(b"cut short")
    assert np.array_equal(designs.place(A, B, poles), np.asarray(control.place(A, B, poles)))
    assert np.array_equal(designs.place(A, B, poles), np.asarray(control.place(A, B, poles)))  # rewritten whole


def test_without_a_cache_or_where_it_cannot_be_written_the_design_is_made_each_time(tmp_path, monkeypatch):
    A, B = next(_systems(4))
    poles = [-1.0, -2.0, -3.0, -4.0]
    want = np.asarray(control.place(A, B, poles))
    monkeypatch.setenv(designs.CACHE_VARIABLE, "off")
    assert designs.cache_folder() is None and np.array_equal(designs.place(A, B, poles), want)
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    monkeypatch.setenv(designs.CACHE_VARIABLE, str(blocked))
    assert np.array_equal(designs.place(A, B, poles), want)
    assert blocked.read_text() == "not a folder"


def test_python_controls_errors_are_value_errors_and_are_not_stored(cache):
    A, B = next(_systems(5))
    with pytest.raises(ValueError):
        designs.place(A, B, [-1.0, -2.0])  # two poles for four states
    assert not cache.exists() or not list(cache.iterdir())


def test_a_command_whose_designs_are_stored_does_not_import_python_control(tmp_path):
    """The first `simulate` designs the paper's gain (python-control); a second process reads it back and never
    imports python-control, scipy.signal or matplotlib."""
    code = ("import sys\nfrom acrobot_mj.cli import main\nmain(['simulate', '--duration', '0.05'])\n"
            "print(sorted(m for m in ('control', 'scipy.signal', 'matplotlib') if m in sys.modules))")
    env = {**os.environ, designs.CACHE_VARIABLE: str(tmp_path)}
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
            for _ in range(2)]
    assert all(r.returncode == 0 for r in runs), [r.stderr for r in runs]
    assert runs[0].stdout.splitlines()[-1] == "['control', 'matplotlib', 'scipy.signal']"
    assert runs[1].stdout.splitlines()[-1] == "[]"
    assert runs[0].stdout.splitlines()[:-1] == runs[1].stdout.splitlines()[:-1]  # the same run, printed alike
