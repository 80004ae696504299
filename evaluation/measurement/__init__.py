"""The measurement side of the evaluation: the code that reads ground truth.

- :mod:`evaluation.measurement.optimal_path`: the optimal path's length ``d_star`` from
  the start to the goal region on the true forest, and the forest's difficulty figures;
- :mod:`evaluation.measurement.scores`: SPL, time score and speed error against it;
- :mod:`evaluation.measurement.task`: both, for one flown episode (the task columns of
  ``episodes.csv``);
- :mod:`evaluation.measurement.optimal_path3d`: ``d_star`` and the difficulty in the 3D
  world;
- :mod:`evaluation.measurement.oracle`: the privileged reference pilot, the MPC flying on
  the true forest's map (and the hook both worlds' oracles share);
- :mod:`evaluation.measurement.oracle3d` and :mod:`evaluation.measurement.shape_voxels`:
  the 3D world's oracle, the 3D MPC on the voxels the true shapes' surfaces touch.

Nothing here is ever shown to a pilot: ``planners/`` may not import this package
(``tests/test_no_cheating.py``).
"""
