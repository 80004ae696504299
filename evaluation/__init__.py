"""Head-to-head evaluation of UAVForest-v0 pilots (the engine behind ``evaluate.py``).

One concept per module; the flat modules plan and fly, the two subpackages are the sides
a rule separates:

- :mod:`evaluation.cells`, :mod:`evaluation.conditions`, :mod:`evaluation.suites`: the
  grid (preset x commanded speed x density x condition, and in the 3D world the share of
  3D obstacles) and its named suites;
- :mod:`evaluation.plan`: what to fly, as picklable jobs (planner, cell, seed); the
  pilots' seeds are :func:`uav_nav_gym.seeding.policy_seed` of the episode seeds;
- :mod:`evaluation.worker`: fly one job in a fresh env with a fresh policy (runs in
  worker processes; an exception becomes an error row, never a crash);
- :mod:`evaluation.runner` and :mod:`evaluation.ray_backend`: the process pool and the
  Ray backend that run the jobs;
- :mod:`evaluation.store`: ``episodes.csv`` (appended and flushed per episode, resumable)
  and ``trajectories/*.npz`` (the episodes the figures are drawn from);
- :mod:`evaluation.cli`: argument parsing, the command ``python evaluate.py``;
- :mod:`evaluation.measurement`, the code that reads ground truth (``planners/`` may not
  import it, ``tests/test_no_cheating.py``): :mod:`~evaluation.measurement.optimal_path`
  (``d_star`` and the forest's difficulty), :mod:`~evaluation.measurement.scores` (SPL,
  time score, speed error), :mod:`~evaluation.measurement.task` (both, per episode),
  :mod:`~evaluation.measurement.oracle` and :mod:`~evaluation.measurement.oracle3d` (the
  privileged MPC on the true map, in each world);
- :mod:`evaluation.reporting`, from rows to tables and figures (run by the parent process
  only, after the flights): :mod:`~evaluation.reporting.statistics` (intervals and paired
  tests, scipy.stats), :mod:`~evaluation.reporting.summary` and
  :mod:`~evaluation.reporting.robustness` (per (cell, planner) aggregates, paired
  comparisons, the change against nominal, the paper's Table I, written as
  ``summary.json`` and ``summary.md``), :mod:`~evaluation.reporting.report` (the same
  tables for the console, rich), :mod:`~evaluation.reporting.plotting` (the figures'
  common ground), :mod:`~evaluation.reporting.figures` and
  :mod:`~evaluation.reporting.grid_figures` (PNG figures after the paper's Figs. 3-6, and
  the speed x density grid), :mod:`~evaluation.reporting.forest3d_figures` (the 3D
  world's: a forest in 3D with every pilot's path, success against cell).

Importing this package imports none of its modules. Spawned worker processes re-import
``evaluate.py`` and so :mod:`evaluation.cli`, which imports the reporting subpackage only
after the flights and a planner's module only when a job flies it.
"""
