"""Robustness benchmark in the form of the double_pendulum project's robustness leaderboard v2 (acrobot).

Followed source (dfki-ric-underactuated-lab/double_pendulum, commits in ``docs/research/baselines.md`` 2.2):
``leaderboard/acrobot/robustness_v2/benchmark_controller.py`` (settings), ``src/python/double_pendulum/analysis/
benchmark.py`` (class ``benchmarker``), ``analysis/benchmark_scores.py`` (``get_scores``),
``simulation/simulation.py`` and ``simulation/perturbations.py``, and ``leaderboard/acrobot/robustness_v2/
create_leaderboard.py`` (the overall score = the mean of the six category scores).

Categories (21 levels each). Every controller is designed for the paper's arm (21); only the ``model`` category
simulates another arm (a model error), the others change the signal path:

* ``model`` (model error): m1 l1, J1, m2 l2, m2, J2 of the simulated arm scaled by 0.75 ... 1.25 one at a time,
  and joint damping b1, b2 and Coulomb friction c1, c2 of the simulated arm; 1 run per level; score = successes /
  runs over all 9 x 21.
* ``velocity_noise``: Gaussian noise on the measured q1dot, q2dot, sigma = 0 ... 0.5 rad/s; 10 runs per level;
  a level passes when more than half its runs succeed; score = passing levels / levels.
* ``torque_noise``: Gaussian noise on the applied torque, sigma = 0 ... 1.1 N m x ``TORQUE_SCALE``; 10 runs
  per level; scored like velocity noise.
* ``torque_response``: first-order response ``tau = tau_last + k (tau_c - tau_last)``, k = 0.1 ... 2.0; 1 run per
  level; score = successes / runs.
* ``delay``: measurement delay 0 ... 0.04 s (whole physics steps); 1 run per level; successes / runs.
* ``perturbation``: 50 random profiles of 6 Gaussian torque pulses (3 on each joint, the passive one too),
  |a| = 0.5 ... 5 N m x ``TORQUE_SCALE``, sigma = 0.05 ... 0.1 s; successes / runs.

Departures from theirs (each also in the docstring of the piece it concerns):

* damping and friction: levels 0 ... max instead of their -max ... +max (MuJoCo's damping and frictionloss are
  >= 0; a negative friction is an energy source no arm has);
* no torque limit in the simulator: their 6 N m (38 N m here) would rule out the paper's method (282 N m); a
  controller's own limit (Spong's 20 N m) stays;
* timestep 2 ms and 10 s like theirs, but MuJoCo RK4 calls the controller at each stage; noise and delayed
  measurements are held over the step (see :mod:`acrobot_mj.sim.disturb`); the pulses are evaluated at the stage
  times (theirs: held over the step);
* the delay is rounded to whole steps (theirs truncates, ``int(delay / dt)``; at their 21 levels and 2 ms the
  steps are the same);
* their random numbers come from an unseeded global generator; ours from ``numpy.random.SeedSequence(seed)``,
  one child per run, so that a benchmark is reproducible run by run.

The modules, in the order the data flows: :mod:`~acrobot_mj.studies.robustness.setup` (the arm a benchmark runs
on and the scales of its levels), :mod:`~acrobot_mj.studies.robustness.cases` (the categories, their levels, the
runs of each and the simulated arm of a model error), :mod:`~acrobot_mj.studies.robustness.runs` (one run, the
benchmark's runner and the controllers it builds), :mod:`~acrobot_mj.studies.robustness.scores` (success and the
scores), :mod:`~acrobot_mj.studies.robustness.report` (the Markdown table, ``robustness.json`` and the figures of
:mod:`acrobot_mj.viz.robustness_figures`).
"""
