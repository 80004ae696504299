"""The reporting side of the evaluation: from ``episodes.csv`` rows to tables and figures.

- :mod:`evaluation.reporting.statistics`: intervals and paired tests (scipy.stats);
- :mod:`evaluation.reporting.summary`: per (cell, planner) aggregates, paired comparisons
  and the paper's Table I, written as ``summary.json`` and ``summary.md``;
- :mod:`evaluation.reporting.robustness`: each condition against nominal (the ``robust``
  suite's table and figure);
- :mod:`evaluation.reporting.report`: the same tables on the console (rich);
- :mod:`evaluation.reporting.plotting`: the figures' common ground (a figure, its file,
  each planner's colour), imported by every figure module and importing none of them;
- :mod:`evaluation.reporting.figures`, :mod:`evaluation.reporting.grid_figures`: the PNG
  figures after the paper's Figs. 3-6, and the speed x density grid;
- :mod:`evaluation.reporting.forest3d_figures`: the 3D world's figures (one forest in 3D
  with every pilot's path; success against cell with Wilson bands).

Only the parent process reports; the workers that fly episodes never import this package
(:func:`evaluation.cli.run` imports it after the flights).
"""
