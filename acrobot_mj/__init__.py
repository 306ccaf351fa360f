"""acrobot-mj: the vertical Acrobot in MuJoCo, with the trajectory-planning swing-up of the paper
"A Simple Control Strategy Based on Trajectory Planning for Vertical Acrobot".

Layers, with data flowing one way (each a subpackage; a module imports only its own layer and those above it
here, which ``tests/test_layout.py`` checks):

* :mod:`acrobot_mj.arm`: the arm and its physics: parameters, arm descriptions (any number of links), MJCF,
  the analytic models (the paper's closed form (1)-(8) and the n-link model) and their checks against MuJoCo;
* :mod:`acrobot_mj.controllers`: the planned trajectory and the controllers (the paper's, the energy baseline,
  the robust variants);
* :mod:`acrobot_mj.sim`: the runner, the callback installation, the compiled callback, the ODE reference,
  disturbances, logs;
* :mod:`acrobot_mj.viz`: offscreen rendering, videos, figures;
* :mod:`acrobot_mj.studies`: reproduction of the paper, parameter search, comparison, robustness, benchmarks;
* :mod:`acrobot_mj.cli`: the ``acrobot-mj`` command, the only code that knows argparse.

``acrobot_mj.simulate`` is :func:`acrobot_mj.sim.runner.simulate`, the one runner for every arm (loaded on first
use, so ``import acrobot_mj`` stays free of MuJoCo); the arms are in :mod:`acrobot_mj.arm` (``ARMS``,
``arm_from``), the controllers in :mod:`acrobot_mj.controllers`.
"""

import importlib

from acrobot_mj.errors import AcrobotError, DivergenceError, ModelMismatchError, ParameterError, RenderError
from acrobot_mj.arm.params import PAPER, PAPER_PRINTED, AcrobotParams

__version__ = "0.1.0"

__all__ = [
    "AcrobotError",
    "AcrobotParams",
    "DivergenceError",
    "ModelMismatchError",
    "PAPER",
    "PAPER_PRINTED",
    "ParameterError",
    "RenderError",
    "__version__",
    "simulate",
]

#: name -> module of the names this package gives from higher layers, imported when first read
_LAZY = {"simulate": "acrobot_mj.sim.runner"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
