"""The MPC pilot of Bui et al. 2024, one module a stage.

``voxel_map`` (lidar -> occupancy grid), ``jps`` (Jump Point Search; the policy runs it on
the map's occupied columns at flight altitude), ``lookahead`` (the vehicle's place on its
path and the first point ahead the map does not vouch for: the path check's and the safe
speed's compiled look-ahead), ``problem`` (the SLSQP optimal-control
problem and its solver), ``kernels`` (its compiled cost, gradient, constraints and
Jacobian), ``slsqp`` (a lean driver for scipy's SLSQP routine) and ``policy``
(:class:`MpcPolicy`, which ties them together). Built by
``planners.make_policy("mpc", spec, **options)``; importing this package does not load
the heavy modules.
"""
