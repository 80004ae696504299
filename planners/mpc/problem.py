"""The optimisation core of the MPC motion planner of Bui et al. 2024, section III.

Pipeline around this module: point cloud -> voxel grid -> JPS path -> ``P`` reference
points spaced ``v_ref * tau`` along the path -> **this optimisation** -> the planned
states are tracked by an attitude/thrust controller. This module is standalone: it knows
nothing about the env, the voxel map or the controller.

Model (eq. (3) as we implement it)
----------------------------------
State ``x = [p, v, a]`` in R^9, world frame: position ``p`` [m], velocity ``v`` [m/s] and
the acceleration the rotors produce beyond hovering ``a`` [m/s^2] (``a = 0`` is hover).
Input ``u`` in R^3 is the jerk [m/s^3]. Continuous model with the linear drag bound
``D = diag(drag)`` [1/s]::

    p' = v,    v' = a - D v,    a' = u.

Discretised with period ``tau`` in one of two ways (``MpcParameters.model``):

- ``"paper"`` (eq. (3) of the paper, the default of :class:`MpcParameters`): drag enters
  the velocity row by an Euler step, the input enters as for an exact triple integrator,
  and the position row ignores the drag (exact only with ``drag = 0``)::

    A = [[I, tau I, tau^2/2 I],        B = [[tau^3/6 I],
         [0, I - tau D, tau I],             [tau^2/2 I],
         [0, 0, I]]                         [tau I]]

- ``"exact"``: the zero-order-hold discretisation of the continuous model, ``[A B; 0 I] =
  expm([[F, G], [0, 0]] tau)`` with ``F``, ``G`` the continuous system and input matrices
  (scipy.linalg.expm). With drag 0.5 /s and tau = 0.1 s the paper's position row is off
  by ``D v tau^2 / 2`` = 2.5 mm per step at 1 m/s.

Either way ``x_{k+1} = A x_k + B u_k``, and each axis evolves on its own.

Offset-free prediction: ``solve(..., disturbance=d)`` adds a constant external acceleration
``d`` [m/s^2] to the velocity row (``v' = a - D v + d``). Over one step with ``u = 0`` the
acceleration state is constant, so ``d`` moves ``p`` and ``v`` as ``A``'s acceleration
column does; the predicted states gain ``Psi d`` (independent of ``U``), which is added to
the free response, so cost, constraints and kernels are unchanged. The plan's ``a`` is then
the rotors' share: in a steady wind it settles at ``-d``, and ``a_max`` bounds it.

Problem (eqs. (4)-(9))
----------------------
Decision variables ``U = (u_0, ..., u_{P-1})`` flattened to ``(3P,)``. The predicted
states ``x_1..x_P`` are linear in ``U``: ``X = Phi x0 + Gamma U`` (see
:meth:`MpcSolver.prediction_matrices`), so every cost term and constraint below is a
cheap matrix product with an analytic gradient. The cost is ``J = J_t + J_s + J_c + J_j``:

- tracking ``J_t = w_t sum_k |p_k - r_k|^2`` over the reference points ``r_k``, where
  ``reference[k - 1]`` is the target for ``p_k``, i.e. for time ``k tau`` ahead;
- speed ``J_s = w_s sum_k (|v_k|^2 - v_ref^2)^2``;
- collision ``J_c = w_c sum_k sum_j sigma(kappa (d_safe - |p_k - o_j|))`` with ``sigma``
  the logistic function over the obstacle points ``o_j`` the caller passes. With
  ``obstacle_shape="column"`` each point stands for a vertical column through it (a tree
  trunk seen as an occupied map column) and ``|p_k - o_j|`` is the horizontal distance:
  the plan then cannot buy clearance by climbing away from a point that only marks a
  trunk's position;
- jerk ``J_j = w_j sum_k |u_k|^2``;

subject to ``v_max^2 - |v_k|^2 >= 0``, ``a_max^2 - |a_k|^2 >= 0`` (k = 1..P) and
``u_max^2 - |u_k|^2 >= 0`` (k = 0..P-1). It is solved with SLSQP, warm-started from the
previous plan shifted by one step (:meth:`MpcSolver.shifted`).

All three limits bound a vector's Euclidean norm, as the paper writes them (``|v|``,
``|a|``, ``|u|``). For the jerk this is also the physical reading: a per-component box
``|u_k,i| <= u_max`` would allow sqrt(3) times more jerk along a diagonal than along an
axis, so the plan (and the flight) would change if the forest were rotated about the
vertical. The norm bound is rotation-invariant. It is also cheaper to solve: SLSQP turns
box bounds into 2 rows per variable of its quadratic subproblem (120 rows for 60
variables), against one row per step (20) for the norm, and those rows were most of the
subproblem's time (110 against 41 us per iteration, measured on the paper forest).

Default weights (see :class:`MpcParameters`)
--------------------------------------------
``w_t = 1 /m^2``, ``w_s = 1 s^4/m^4``, ``w_j = 0.1 s^6/m^2``, ``w_c = 10`` per point and
step, ``kappa = 10 /m``, ``d_safe = 0.5 m``. Why:

- tracking is the main objective; a unit speed weight keeps the speed near ``v_ref``
  without fighting a reference that already moves at ``v_ref`` (both terms agree then);
- the jerk weight is small (``|u| <= u_max = 1`` anyway) and only regularises the plan;
- the collision term has to win against tracking near an obstacle: at ``d = d_safe`` one
  point costs ``w_c / 2 = 5`` per step, a 0.5 m detour ``w_t * 0.25``. The slope
  ``kappa = 10 /m`` makes a point negligible (``sigma < 0.05``) beyond ``d_safe + 0.3 m``
  and saturated inside ``d_safe - 0.3 m``, leaving SLSQP a gradient across the band.
  Equilibrium clearance is where the pull of tracking balances the push of the points,
  roughly ``d_safe + ln(N w_c kappa / (2 w_t detour)) / kappa`` for ``N`` points at about
  the same distance: ~0.8 m for one point, ~1 m for a trunk sampled by ~80 points. The
  push grows only logarithmically with ``N``, but the caller should still pass a
  downsampled set (e.g. one point per voxel): ``w_c`` is per point.

``d_safe`` is measured from the points as given: pass raw lidar returns with
``safety_distance = vehicle radius + margin`` (0.25 m + 0.25 m by default), or centres of
an occupancy grid already inflated by the vehicle radius with ``safety_distance = margin``.

What the paper's limits allow: with ``u_max = 1 m/s^3`` the plan can move at most
``u_max T^3 / 6 = 1.3 m`` sideways over the ``T = P tau = 2 s`` horizon, and stopping
from 1 m/s cruise takes about 1.5 m. A point on the path closer than that cannot be
avoided by this optimisation alone; the JPS reference is expected to go around obstacles.
On an exactly symmetric problem (a point exactly on a straight reference) the collision
gradient has no sideways component, so the plan stops short instead of bending.

Failures
--------
Nothing raises out of :meth:`MpcSolver.solve` for numerical reasons. An initial state no
jerk can make feasible at step 1 (e.g. far faster than ``v_max``), an exception in the
minimiser, a non-finite result, or a result violating the constraints by more than
``constraint_tolerance`` is replaced by a fallback plan (the warm start, i.e. the previous
plan shifted, else a braking plan) and recorded in :attr:`MpcSolution.status` and
:attr:`MpcSolution.fallback`. An unconverged but feasible result (iteration limit) is
used, with ``success=False``.

Performance
-----------
Run planner processes with one BLAS thread (``OPENBLAS_NUM_THREADS=1`` set before scipy
is imported). SLSQP's LAPACK calls in scipy's bundled OpenBLAS otherwise spawn threads
even for these ~60-variable problems; on a loaded 2-core machine that made solves about
10x slower in our measurements. The cost, gradient, constraints and Jacobian are
evaluated by the compiled kernels of :mod:`planners.mpc.kernels`, all four in one pass at
each point SLSQP visits. ``benchmarks/bench_mpc.py`` and ``benchmarks/bench_mpc_solver.py``
report timings.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg

from planners.mpc import kernels as mpc_kernels
from planners.mpc import slsqp

__all__ = [
    "DISCRETE_MODELS",
    "OBSTACLE_SHAPES",
    "DiscreteModel",
    "Fallback",
    "Minimizer",
    "MpcParameters",
    "MpcProblem",
    "MpcSolution",
    "MpcSolver",
    "ObstacleShape",
    "discrete_model",
]

logger = logging.getLogger(__name__)

STATE_DIM = 9
INPUT_DIM = 3
# Slices of the state x = [p, v, a]; named so that no code indexes states by magic number.
POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
ACCELERATION = slice(6, 9)

DiscreteModel = Literal["paper", "exact"]
"""Which discretisation of the continuous model (see the module docstring)."""
DISCRETE_MODELS: tuple[DiscreteModel, ...] = ("paper", "exact")

ObstacleShape = Literal["point", "column"]
"""What an obstacle point passed to the solver stands for (see ``MpcParameters``)."""
OBSTACLE_SHAPES: tuple[ObstacleShape, ...] = ("point", "column")

Fallback = Literal["shifted_previous", "braking"]
"""Which safe plan replaced a failed optimisation."""

Minimizer = Callable[..., Any]
"""A ``scipy.optimize.minimize``-compatible callable: ``minimizer(fun, x0, **kwargs)``
returning an object with ``x``, ``success``, ``message`` and optionally ``nit``."""

# A point whose logistic argument is below this for every reachable position contributes
# less than sigma(-14) ~ 8e-7 * w_c per step and is dropped before the solve.
_NEGLIGIBLE_LOGIT = -14.0
# Speed, acceleration and jerk: P rows each in the constraint vector.
_CONSTRAINT_BLOCKS = 3
# Index of v_ref^2 in MpcSolver._weights (the kernels' layout, planners.mpc.kernels).
_SPEED_TARGET = 2
# Braking plan: target acceleration -v / _BRAKING_TIME, approached with a first-order
# response of _BRAKING_RESPONSE; with drag 0.5 /s this is a well-damped (zeta ~ 0.7) stop.
_BRAKING_TIME = 1.0  # [s]
_BRAKING_RESPONSE = 0.5  # [s]


def _as_vector(value: Any, name: str, length: int) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (length,):
        raise ValueError(
            f"{name} has shape {array.shape}: expected ({length},). "
            f"Pass a flat array of {length} floats."
        )
    return array


def _iterations(result: Any) -> int:
    """``result.nit`` as an int, 0 if missing or not a number (injected minimisers)."""
    try:
        return int(getattr(result, "nit", 0))
    except (TypeError, ValueError, OverflowError):
        return 0


def discrete_model(
    tau: float, drag: Any, model: DiscreteModel = "paper"
) -> tuple[np.ndarray, np.ndarray]:
    """The discrete model ``x_{k+1} = A x_k + B u_k`` (see the module docstring).

    Args:
        tau: sampling period [s], finite and > 0.
        drag: (3,) diagonal of the linear drag bound ``D`` [1/s], each finite and >= 0, with
            ``tau * drag < 1`` (otherwise the paper's Euler drag step ``I - tau D`` reverses
            the velocity every step; checked for both models, so that they accept the same
            arguments).
        model: ``"paper"`` (eq. (3)) or ``"exact"`` (zero-order hold, matrix exponential).

    Returns:
        ``A`` (9, 9) and ``B`` (9, 3), float64, for the state ``[p, v, a]`` and jerk input.

    Raises:
        ValueError: if ``tau`` or ``drag`` is out of range or ``drag`` is not of shape (3,).
    """
    if not (isinstance(tau, (int, float, np.floating, np.integer)) and math.isfinite(tau)):
        raise ValueError(f"tau={tau!r} is invalid: expected a finite period in seconds.")
    tau = float(tau)
    if tau <= 0:
        raise ValueError(f"tau={tau!r} is invalid: expected a period > 0 s.")
    d = _as_vector(drag, "drag", 3)
    if not (np.all(np.isfinite(d)) and np.all(d >= 0)):
        raise ValueError(f"drag={d.tolist()} is invalid: expected three finite values >= 0 1/s.")
    if np.any(tau * d >= 1.0):
        raise ValueError(
            f"tau * drag = {(tau * d).tolist()} is invalid: expected every entry < 1 so that "
            "the discrete drag step I - tau D keeps the velocity's sign; use a shorter tau."
        )
    if model not in DISCRETE_MODELS:
        raise ValueError(f"model={model!r} is invalid: expected one of {DISCRETE_MODELS}.")
    eye = np.eye(3)
    if model == "exact":
        # Van Loan's block: expm([[F, G], [0, 0]] tau) = [[A, B], [0, I]] (zero-order hold).
        block = np.zeros((STATE_DIM + INPUT_DIM, STATE_DIM + INPUT_DIM))
        block[POSITION, VELOCITY] = eye
        block[VELOCITY, VELOCITY] = -np.diag(d)
        block[VELOCITY, ACCELERATION] = eye
        block[ACCELERATION, STATE_DIM:] = eye
        exponential = scipy.linalg.expm(block * tau)
        return exponential[:STATE_DIM, :STATE_DIM].copy(), exponential[
            :STATE_DIM, STATE_DIM:
        ].copy()
    a_matrix = np.zeros((STATE_DIM, STATE_DIM))
    a_matrix[POSITION, POSITION] = eye
    a_matrix[POSITION, VELOCITY] = tau * eye
    a_matrix[POSITION, ACCELERATION] = tau**2 / 2 * eye
    a_matrix[VELOCITY, VELOCITY] = eye - tau * np.diag(d)
    a_matrix[VELOCITY, ACCELERATION] = tau * eye
    a_matrix[ACCELERATION, ACCELERATION] = eye
    b_matrix = np.zeros((STATE_DIM, INPUT_DIM))
    b_matrix[POSITION] = tau**3 / 6 * eye
    b_matrix[VELOCITY] = tau**2 / 2 * eye
    b_matrix[ACCELERATION] = tau * eye
    return a_matrix, b_matrix


def _require(condition: bool, field_name: str, got: object, expected: str) -> None:
    if not condition:
        raise ValueError(f"{field_name}={got!r} is invalid: expected {expected}.")


def _positive(value: float) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


def _non_negative(value: float) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value >= 0


@dataclass(frozen=True)
class MpcParameters:
    """Everything that defines the MPC problem; defaults follow Bui et al. 2024.

    Attributes:
        horizon: ``P``, number of predicted steps (and of reference points).
        period: ``tau``, prediction step [s]; usually the control period.
        drag: (3,) diagonal of the linear drag bound ``D_max`` [1/s].
        max_speed: ``v_max`` [m/s].
        max_acceleration: ``a_max`` [m/s^2] on the acceleration beyond hover (default g).
        max_jerk: ``u_max`` [m/s^3], bound on the jerk's norm ``|u_k|``.
        reference_speed: ``v_ref`` [m/s], the speed the reference points move at.
        safety_distance: ``d_safe`` [m], measured from the obstacle points as passed
            (vehicle radius + margin for raw returns, margin alone for inflated occupancy).
        tracking_weight: ``w_t`` [1/m^2].
        speed_weight: ``w_s`` [s^4/m^4].
        collision_weight: ``w_c`` per obstacle point and step [-].
        jerk_weight: ``w_j`` [s^6/m^2].
        collision_steepness: ``kappa`` [1/m], slope of the logistic collision cost.
        obstacle_shape: ``"point"`` (the paper's: 3D distance to each obstacle point) or
            ``"column"`` (each point marks a vertical column; horizontal distance).
        model: the discretisation, ``"paper"`` (eq. (3)) or ``"exact"`` (zero-order hold
            of p' = v, v' = a - D v, a' = u); see the module docstring.
        max_iterations: SLSQP iteration limit (real-time budget).
        tolerance: SLSQP ``ftol`` (absolute, on the cost and optimality conditions).
        constraint_tolerance: largest accepted violation of ``|v| <= v_max`` [m/s],
            ``|a| <= a_max`` [m/s^2] or ``|u| <= u_max`` [m/s^3] by the minimiser's
            result (converged or not); beyond it the fallback plan is used.
    """

    horizon: int = 20
    period: float = 0.1
    drag: tuple[float, float, float] = (0.5, 0.5, 0.5)
    max_speed: float = 2.0
    max_acceleration: float = 9.81
    max_jerk: float = 1.0
    reference_speed: float = 1.0
    safety_distance: float = 0.5
    tracking_weight: float = 1.0
    speed_weight: float = 1.0
    collision_weight: float = 10.0
    jerk_weight: float = 0.1
    collision_steepness: float = 10.0
    obstacle_shape: ObstacleShape = "point"
    model: DiscreteModel = "paper"
    max_iterations: int = 40
    tolerance: float = 1e-4
    constraint_tolerance: float = 1e-3

    def __post_init__(self) -> None:
        _require(
            isinstance(self.horizon, int)
            and not isinstance(self.horizon, bool)
            and self.horizon >= 1,
            "horizon",
            self.horizon,
            "an integer >= 1 (number of predicted steps)",
        )
        _require(_positive(self.period), "period", self.period, "a finite period > 0 s")
        _require(
            len(self.drag) == 3 and all(_non_negative(d) for d in self.drag),
            "drag",
            self.drag,
            "three finite coefficients >= 0 1/s",
        )
        _require(
            all(self.period * d < 1 for d in self.drag),
            "drag",
            self.drag,
            f"period * drag < 1 for every axis (period={self.period} s)",
        )
        for name, unit in (
            ("max_speed", "m/s"),
            ("max_acceleration", "m/s^2"),
            ("max_jerk", "m/s^3"),
            ("collision_steepness", "1/m"),
            ("tolerance", ""),
            ("constraint_tolerance", ""),
        ):
            value = getattr(self, name)
            _require(_positive(value), name, value, f"a finite value > 0 {unit}".rstrip())
        for name in (
            "reference_speed",
            "safety_distance",
            "tracking_weight",
            "speed_weight",
            "collision_weight",
            "jerk_weight",
        ):
            value = getattr(self, name)
            _require(_non_negative(value), name, value, "a finite value >= 0")
        _require(
            self.obstacle_shape in OBSTACLE_SHAPES,
            "obstacle_shape",
            self.obstacle_shape,
            f"one of {OBSTACLE_SHAPES}",
        )
        _require(self.model in DISCRETE_MODELS, "model", self.model, f"one of {DISCRETE_MODELS}")
        _require(
            self.reference_speed <= self.max_speed,
            "reference_speed",
            self.reference_speed,
            f"a speed <= max_speed={self.max_speed} m/s",
        )
        _require(
            isinstance(self.max_iterations, int)
            and not isinstance(self.max_iterations, bool)
            and self.max_iterations >= 1,
            "max_iterations",
            self.max_iterations,
            "an integer >= 1",
        )


@dataclass(frozen=True)
class MpcSolution:
    """One solved (or replaced) MPC problem.

    Attributes:
        inputs: (P, 3) jerk ``u_0..u_{P-1}``, world frame [m/s^3]; apply ``inputs[0]`` now.
        states: (P, 9) predicted ``x_1..x_P`` = ``[p, v, a]`` from ``inputs``, world frame.
        cost: ``J`` of ``inputs`` [-], finite.
        success: True iff the minimiser reported convergence and its result was used.
        status: the minimiser's message, or which failure happened and which fallback
            replaced it.
        iterations: minimiser iterations (0 if it raised or does not report them).
        solve_time_s: wall time of :meth:`MpcSolver.solve` [s].
        fallback: None if ``inputs`` are the minimiser's result, else which safe plan
            replaced it.
        max_violation: largest constraint violation of ``inputs``/``states``, in the
            units of the violated bound (m/s, m/s^2 or m/s^3); <= 0 means feasible.
    """

    inputs: np.ndarray
    states: np.ndarray
    cost: float
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    fallback: Fallback | None = None
    max_violation: float = 0.0

    @property
    def used_fallback(self) -> bool:
        """True if the plan is a fallback, not the minimiser's result."""
        return self.fallback is not None


class MpcProblem:
    """Cost, gradient and constraints of one MPC instance, as functions of ``U`` (3P,).

    Built by :meth:`MpcSolver.problem`; exposed so that tests and diagnostics can evaluate
    exactly what the minimiser sees. ``U`` is the flattened jerk sequence, ``U[3 j + i]`` =
    component ``i`` of ``u_j`` [m/s^3].

    Attributes:
        obstacles: (M', 3) the obstacle points that can affect the cost, world frame [m]:
            the caller's points minus those too far from every position reachable within
            the jerk bound to contribute more than ``sigma(-14) * w_c`` per step.
    """

    def __init__(
        self,
        solver: MpcSolver,
        x0: np.ndarray,
        reference: np.ndarray,
        obstacles: np.ndarray,
        disturbance: np.ndarray | None = None,
        speed_target: float | None = None,
    ) -> None:
        self._s = solver
        # The speed term's target v_ref^2 is the solver's unless this instance asks for
        # another (the safe speed of planners.stopping): a copy of the weights, the same
        # kernels.
        self._weights = solver._weights
        if speed_target is not None:
            self._weights = solver._weights.copy()
            self._weights[_SPEED_TARGET] = speed_target**2
        # The kernels work relative to x0's position (see planners.mpc.kernels).
        self._centre = x0[POSITION].copy()
        self._free = mpc_kernels.free_response(solver._phi, x0)
        if disturbance is not None:
            # Offset-free: a constant external acceleration moves every predicted state by
            # Psi d, independent of U, so it joins the free response (the kernels see it
            # there and need no extra argument).
            self._free += (solver._psi @ disturbance).reshape(self._free.shape)
        self._reference = reference - self._centre
        relevant = self._relevant(obstacles - self._centre)
        self.obstacles = obstacles[relevant]
        self._obstacles = np.ascontiguousarray((obstacles - self._centre)[relevant])
        # (point as bytes, constraints, Jacobian) of the last scaled_cost_and_gradient.
        self._evaluated: tuple[bytes, np.ndarray, np.ndarray] | None = None

    def _relevant(self, obstacles: np.ndarray) -> np.ndarray:
        """(M,) mask of the obstacle points (relative to x0's position) that can matter:
        the others are farther from every reachable position than ``d_safe`` plus the
        distance at which the logistic is negligible."""
        prm = self._s.parameters
        cutoff = prm.safety_distance - _NEGLIGIBLE_LOGIT / prm.collision_steepness
        p_free = np.ascontiguousarray(self._free[:, POSITION])
        s = self._s
        return mpc_kernels.within_reach(p_free, obstacles, s._reach, cutoff, s._vertical)

    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """(P, 9) states ``x_1..x_P`` for ``inputs`` (3P,) or (P, 3)."""
        states = np.empty((self._s.parameters.horizon, STATE_DIM))
        mpc_kernels.predict(self._inputs(inputs), self._free, self._s._gains, self._centre, states)
        return states

    def _inputs(self, u: np.ndarray) -> np.ndarray:
        """``U`` (3P,) as the kernels' contiguous (P, 3) float64 array."""
        return np.ascontiguousarray(u, dtype=np.float64).reshape(-1, INPUT_DIM)

    def cost_and_gradient(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        """``J(U)`` [-] and ``dJ/dU`` (3P,)."""
        gradient = np.empty((self._s.parameters.horizon, INPUT_DIM))
        value = self._cost(u, gradient, True)
        return value, gradient.ravel()

    def cost(self, u: np.ndarray) -> float:
        """``J(U)`` [-], without the gradient (the finite-difference baseline's calls)."""
        return self._cost(u, self._s._no_gradient, False)

    def _cost(self, u: np.ndarray, gradient: np.ndarray, with_gradient: bool) -> float:
        s = self._s
        return mpc_kernels.cost(
            self._inputs(u),
            self._free,
            s._gains,
            self._reference,
            self._obstacles,
            self._weights,
            gradient,
            with_gradient,
        )

    def gradient(self, u: np.ndarray) -> np.ndarray:
        """``dJ/dU`` (3P,)."""
        return self.cost_and_gradient(u)[1]

    def constraints(self, u: np.ndarray) -> np.ndarray:
        """(3P,) ``[v_max^2 - |v_k|^2, a_max^2 - |a_k|^2, u_max^2 - |u_j|^2]`` (k = 1..P,
        j = 0..P-1), feasible where >= 0."""
        values = np.empty(_CONSTRAINT_BLOCKS * self._s.parameters.horizon)
        self._constraints(u, self._s._unit_scale, values, self._s._no_jacobian, False)
        return values

    def constraint_jacobian(self, u: np.ndarray) -> np.ndarray:
        """(3P, 3P) Jacobian of :meth:`constraints`."""
        return self._jacobian(u, self._s._unit_scale)

    def _jacobian(self, u: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """(3P, 3P) Jacobian of :meth:`constraints` at ``u`` with respect to ``u / scale``
        (``scale`` (P, 3))."""
        horizon = self._s.parameters.horizon
        rows = _CONSTRAINT_BLOCKS * horizon
        jacobian = np.empty((rows, horizon * INPUT_DIM))
        self._constraints(u, scale, np.empty(rows), jacobian, True)
        return jacobian

    def _constraints(
        self,
        u: np.ndarray,
        scale: np.ndarray,
        values: np.ndarray,
        jacobian: np.ndarray,
        with_jacobian: bool,
    ) -> None:
        s = self._s
        mpc_kernels.constraints(
            self._inputs(u),
            scale,
            self._free,
            s._gains,
            s._limits,
            values,
            jacobian,
            with_jacobian,
        )

    # SLSQP works on scaled inputs z = U / scale (see MpcSolver): the functions above in z.
    def scaled_cost(self, z: np.ndarray) -> float:
        """:meth:`cost` of ``U = scale * z``."""
        return self.cost(self._s._scale * z)

    def scaled_cost_and_gradient(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """:meth:`cost_and_gradient` of ``U = scale * z``, the gradient with respect to z.

        The same compiled pass also computes the constraints and their Jacobian at ``z``
        (a few microseconds more) and keeps them: SLSQP asks for them at this point next,
        and :meth:`scaled_constraints` and :meth:`scaled_constraint_jacobian` hand them out
        without a second pass. Each call makes new arrays, so no returned array changes.
        """
        s = self._s
        horizon = s.parameters.horizon
        point = np.ascontiguousarray(z, dtype=np.float64)
        gradient = np.empty((horizon, INPUT_DIM))
        values = np.empty(_CONSTRAINT_BLOCKS * horizon)
        # Fortran order: SLSQP's constraint normals are column-major, so handing this over
        # is a plain copy instead of a transpose.
        jacobian = np.empty((_CONSTRAINT_BLOCKS * horizon, horizon * INPUT_DIM), order="F")
        cost = mpc_kernels.evaluate(
            point.reshape(horizon, INPUT_DIM),
            s._scale_by_step,
            self._free,
            s._gains,
            self._reference,
            self._obstacles,
            self._weights,
            s._limits,
            mpc_kernels.Evaluation(gradient, values, jacobian),
        )
        self._evaluated = (point.tobytes(), values, jacobian)
        return cost, gradient.ravel()

    def _evaluated_at(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The constraints and Jacobian kept by the last :meth:`scaled_cost_and_gradient`
        if it was at ``z``, else None."""
        if self._evaluated is None:
            return None
        at, values, jacobian = self._evaluated
        if np.ascontiguousarray(z, dtype=np.float64).tobytes() != at:
            return None
        return values, jacobian

    def scaled_constraints(self, z: np.ndarray) -> np.ndarray:
        """:meth:`constraints` of ``U = scale * z``."""
        kept = self._evaluated_at(z)
        return kept[0] if kept is not None else self.constraints(self._s._scale * z)

    def scaled_constraint_jacobian(self, z: np.ndarray) -> np.ndarray:
        """:meth:`constraint_jacobian` of ``U = scale * z``, with respect to z."""
        kept = self._evaluated_at(z)
        if kept is not None:
            return kept[1]
        return self._jacobian(self._s._scale * z, self._s._scale_by_step)

    def first_step_infeasibility(self) -> str | None:
        """Why no jerk within ``u_max`` can satisfy the step-1 speed or acceleration bound,
        or None if some can. Exact: ``v_1`` and ``a_1`` are the free response plus ``b u_0``
        (the same gain ``b`` on every axis), so the smallest reachable norm is the free
        response's norm less ``b u_max``."""
        s = self._s
        prm = s.parameters
        first = self._free[0].tolist()
        for name, free, reach, bound, unit in (
            ("v", first[3:6], s._first_step_reach[0], prm.max_speed, "m/s"),
            ("a", first[6:9], s._first_step_reach[1], prm.max_acceleration, "m/s^2"),
        ):
            smallest = max(math.hypot(*free) - reach, 0.0)
            if smallest > bound + prm.constraint_tolerance:
                return (
                    f"infeasible initial state: |{name}_1| >= {smallest:.3g} {unit} > "
                    f"{bound:.3g} {unit} for any jerk within max_jerk"
                )
        return None

    def max_violation(self, inputs: np.ndarray, states: np.ndarray) -> float:
        """Largest violation of the speed [m/s], acceleration [m/s^2] and jerk [m/s^3]
        bounds by ``inputs`` (P, 3) and ``states`` (P, 9); <= 0 means feasible."""
        return mpc_kernels.max_violation(
            self._inputs(inputs), np.ascontiguousarray(states, dtype=np.float64), self._s._limits
        )


class MpcSolver:
    """Solves the MPC problem of the module docstring for a fixed :class:`MpcParameters`.

    The prediction matrices are built once here; :meth:`solve` is then cheap. The solver
    holds no state between calls: the caller keeps the previous :class:`MpcSolution` and
    passes ``solver.shifted(previous)`` as the next warm start.

    Args:
        parameters: the problem definition.
        minimizer: a ``scipy.optimize.minimize``-compatible callable (injectable so tests
            can simulate failures); by default :func:`planners.mpc.slsqp.minimize`, which runs
            scipy's SLSQP without ``minimize``'s per-call overhead when it can.
    """

    def __init__(
        self,
        parameters: MpcParameters | None = None,
        minimizer: Minimizer = slsqp.minimize,
    ) -> None:
        self.parameters = parameters if parameters is not None else MpcParameters()
        self._minimizer = minimizer
        _compile_kernels()
        prm = self.parameters
        horizon = prm.horizon
        self.A, self.B = discrete_model(prm.period, prm.drag, prm.model)

        # powers[k] = A^k, k = 0..P
        powers = [np.eye(STATE_DIM)]
        for _ in range(horizon):
            powers.append(self.A @ powers[-1])
        phi = np.stack(powers[1:])  # (P, 9, 9): x_k = A^k x0 + ...
        gamma = np.zeros((horizon, STATE_DIM, horizon, INPUT_DIM))
        for k in range(1, horizon + 1):
            for j in range(k):
                gamma[k - 1, :, j, :] = powers[k - 1 - j] @ self.B
        self._phi = phi.reshape(horizon * STATE_DIM, STATE_DIM)
        self._gamma = gamma.reshape(horizon * STATE_DIM, horizon * INPUT_DIM)
        # Response to a constant external acceleration d (v' = a - D v + d): over one step
        # with u = 0 the acceleration state is constant, so d moves p and v exactly as the
        # acceleration column of A does (both discretisations), and not a itself.
        kick = self.A[:, ACCELERATION].copy()
        kick[ACCELERATION] = 0.0
        psi = np.zeros((horizon, STATE_DIM, 3))
        response = np.zeros((STATE_DIM, 3))
        for k in range(horizon):
            response = self.A @ response + kick
            psi[k] = response
        self._psi = psi.reshape(horizon * STATE_DIM, 3)
        n_u = horizon * INPUT_DIM
        g_p = gamma[:, POSITION].reshape(n_u, n_u)
        # Per-axis causal gains [b, k, j, i] = d x_{k+1},i / d u_j,i for the position,
        # velocity and acceleration blocks b: the model never couples axes (A and B are
        # per-axis) and x_{k+1} depends on u_0..u_k only, which the kernels rely on.
        blocks = []
        for rows in (POSITION, VELOCITY, ACCELERATION):
            per_axis = gamma[:, rows]  # (P, 3, P, 3)
            off_axis = per_axis * (1.0 - np.eye(3))[None, :, None, :]
            assert not off_axis.any(), "the discrete model must act on each axis separately"
            blocks.append(np.einsum("kiji->kji", per_axis))
        self._gains = np.ascontiguousarray(np.stack(blocks))
        future = np.triu(np.ones((horizon, horizon)), k=1).astype(bool)
        assert not self._gains[:, future].any(), "x_{k+1} must not depend on u_j for j > k"
        # Weight of an obstacle's vertical offset in the collision distance (0: columns).
        self._vertical = 1.0 if prm.obstacle_shape == "point" else 0.0
        self._weights = np.array(
            [
                prm.tracking_weight,
                prm.speed_weight,
                prm.reference_speed**2,
                prm.collision_weight,
                prm.collision_steepness,
                prm.safety_distance,
                prm.jerk_weight,
                self._vertical,
            ]
        )
        # Largest distance jerk within the bound can move p_k from its free response:
        # u_max (k tau)^3 / 6 (full jerk in one direction; drag only shortens it), used to
        # drop far points.
        times = prm.period * np.arange(1, horizon + 1)
        self._reach = prm.max_jerk * times**3 / 6.0
        # How far the jerk bound moves v_1 and a_1 (first_step_infeasibility): B's gain,
        # the same on every axis.
        self._first_step_reach = tuple(
            float(self.B[rows][0, 0]) * prm.max_jerk for rows in (VELOCITY, ACCELERATION)
        )
        # SLSQP starts from an identity Hessian, so it solves for z = U / scale with scale =
        # 1 / sqrt(diag H), H the (constant) Hessian of the tracking and jerk terms: in z
        # their curvature is about 1 on every variable, and SLSQP's first steps are about
        # the right length (fewer iterations and line-search backtracks, measured in
        # benchmarks/bench_mpc.py). Only the conditioning changes, not the problem.
        curvature = np.diag(
            2.0 * prm.tracking_weight * g_p.T @ g_p + 2.0 * prm.jerk_weight * np.eye(n_u)
        )
        self._scale = np.where(curvature > 0, 1.0 / np.sqrt(np.maximum(curvature, 1e-300)), 1.0)
        self._scale_by_step = np.ascontiguousarray(self._scale.reshape(horizon, INPUT_DIM))
        self._unit_scale = np.ones((horizon, INPUT_DIM))
        # Never-read outputs for the kernels' value-only calls.
        self._no_gradient = np.empty((horizon, INPUT_DIM))
        self._no_jacobian = np.empty((1, 1))
        self._limits = np.array([prm.max_speed, prm.max_acceleration, prm.max_jerk])

    def prediction_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``Phi`` (9P, 9) and ``Gamma`` (9P, 3P) with ``X = Phi x0 + Gamma U``.

        Row ``9 (k - 1) + i`` of ``X`` is component ``i`` of ``x_k`` (k = 1..P); column
        ``3 j + i`` of ``Gamma`` is component ``i`` of ``u_j`` (j = 0..P-1). Copies.
        """
        return self._phi.copy(), self._gamma.copy()

    def shifted(self, previous: MpcSolution) -> np.ndarray:
        """The warm start for the next step: ``previous.inputs`` advanced by one step, the
        last input repeated. (P, 3) [m/s^3]."""
        inputs = np.asarray(previous.inputs, dtype=np.float64)
        expected = (self.parameters.horizon, INPUT_DIM)
        if inputs.shape != expected:
            raise ValueError(
                f"previous.inputs has shape {inputs.shape}: expected {expected}; the previous "
                "solution must come from a solver with the same horizon."
            )
        return np.concatenate((inputs[1:], inputs[-1:]), axis=0)

    def limit_jerk(self, inputs: np.ndarray) -> np.ndarray:
        """``inputs`` (..., 3) [m/s^3] with every jerk vector longer than ``u_max`` scaled
        back to ``u_max`` (a copy; shorter ones are unchanged)."""
        return self._limit_jerk(inputs)[0]

    def _limit_jerk(self, inputs: np.ndarray) -> tuple[np.ndarray, bool]:
        """:meth:`limit_jerk` and whether it changed anything."""
        inputs = np.asarray(inputs, dtype=np.float64)
        rows = np.ascontiguousarray(inputs).reshape(-1, INPUT_DIM)
        limited, changed = mpc_kernels.limit_norms(rows, self.parameters.max_jerk)
        return limited.reshape(inputs.shape), changed

    def problem(
        self,
        x0: Any,
        reference: Any,
        obstacles: Any,
        disturbance: Any = None,
        speed_target: float | None = None,
    ) -> MpcProblem:
        """The cost/constraint functions of one instance (validated like :meth:`solve`)."""
        x0_arr, ref, obs = self._validate(x0, reference, obstacles)
        target = self._speed_target(speed_target)
        return MpcProblem(self, x0_arr, ref, obs, self._disturbance(disturbance), target)

    def _speed_target(self, speed_target: float | None) -> float | None:
        """``speed_target`` checked: None, or a finite speed in [0, v_max] [m/s]."""
        if speed_target is None:
            return None
        target = float(speed_target)
        if not (math.isfinite(target) and 0.0 <= target <= self.parameters.max_speed):
            raise ValueError(
                f"speed_target={speed_target!r} is invalid: expected a speed in [0, "
                f"max_speed={self.parameters.max_speed}] m/s (or None for reference_speed)."
            )
        return target

    @staticmethod
    def _disturbance(disturbance: Any) -> np.ndarray | None:
        """``disturbance`` as a finite (3,) float64 array, or None."""
        if disturbance is None:
            return None
        d = _as_vector(disturbance, "disturbance", 3)
        if not mpc_kernels.all_finite(d.reshape(-1)):
            raise ValueError(
                f"disturbance={d.tolist()} is not finite: expected a (3,) world-frame "
                "acceleration [m/s^2] (or None for none)."
            )
        return d

    def braking_inputs(self, x0: Any) -> np.ndarray:
        """(P, 3) jerk [m/s^3] that decelerates from ``x0`` (9,): the acceleration is driven
        toward ``-v / 1 s`` with a 0.5 s response, the jerk's norm limited to ``u_max``,
        along the model's own prediction (closed loop over the horizon)."""
        prm = self.parameters
        x = _as_vector(x0, "x0", STATE_DIM).copy()
        inputs = np.empty((prm.horizon, INPUT_DIM))
        for k in range(prm.horizon):
            target = -x[VELOCITY] / _BRAKING_TIME
            norm = np.linalg.norm(target)
            if norm > prm.max_acceleration:
                target *= prm.max_acceleration / norm
            u = self.limit_jerk((target - x[ACCELERATION]) / _BRAKING_RESPONSE)
            inputs[k] = u
            x = self.A @ x + self.B @ u
        return inputs

    def _validate(
        self, x0: Any, reference: Any, obstacles: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        horizon = self.parameters.horizon
        x0_arr = _as_vector(x0, "x0", STATE_DIM)
        ref = np.asarray(reference, dtype=np.float64)
        if ref.shape != (horizon, 3):
            raise ValueError(
                f"reference has shape {ref.shape}: expected ({horizon}, 3), one world-frame "
                "point [m] per predicted step (the horizon of MpcParameters)."
            )
        obs = np.asarray(obstacles, dtype=np.float64)
        if obs.size == 0:
            obs = np.empty((0, 3))
        if obs.ndim != 2 or obs.shape[1] != 3:
            raise ValueError(
                f"obstacles has shape {obs.shape}: expected (M, 3) world-frame points [m]; "
                "pass np.empty((0, 3)) for none."
            )
        for name, array in (("x0", x0_arr), ("reference", ref), ("obstacles", obs)):
            if not mpc_kernels.all_finite(array.reshape(-1)):
                raise ValueError(
                    f"{name} contains non-finite values: expected finite floats; filter "
                    "out missing lidar returns and check the state estimate."
                )
        return x0_arr, ref, np.ascontiguousarray(obs)

    def solve(
        self,
        x0: Any,
        reference: Any,
        obstacles: Any,
        warm_start: Any = None,
        *,
        analytic_gradients: bool = True,
        disturbance: Any = None,
        speed_target: float | None = None,
    ) -> MpcSolution:
        """Plan the next ``P`` jerk inputs.

        Args:
            x0: (9,) current state ``[p, v, a]``, world frame [m, m/s, m/s^2].
            reference: (P, 3) reference positions, world frame [m]; row ``k - 1`` is the
                target for ``p_k`` (time ``k tau`` ahead).
            obstacles: (M, 3) obstacle points near the horizon, world frame [m]; M may be 0.
            warm_start: (P, 3) initial guess for the jerk [m/s^3], normally
                ``self.shifted(previous)``; None starts from zero jerk. It is also the
                fallback plan if the optimisation fails (if it is finite).
            analytic_gradients: False lets SLSQP use finite differences for the cost and
                the constraints (the slow baseline of the benchmark).
            disturbance: (3,) external acceleration [m/s^2], world frame, held constant
                over the horizon (``v' = a - D v + d``: offset-free MPC); None for 0.
            speed_target: the speed term's target [m/s] for this instance, in place of
                ``reference_speed`` (a pilot slowing to a safe speed); None: v_ref.

        Returns:
            The solution; never raises for numerical failures (see :class:`MpcSolution`).

        Raises:
            ValueError: if an argument has the wrong shape or contains non-finite values
                (except ``warm_start``, whose non-finite values just disable it).
        """
        start = time.perf_counter()
        x0_arr, ref, obs = self._validate(x0, reference, obstacles)
        problem = MpcProblem(
            self, x0_arr, ref, obs, self._disturbance(disturbance), self._speed_target(speed_target)
        )
        guess = self._warm_start(warm_start)

        # A state no jerk can make feasible at step 1 would only cost SLSQP its whole
        # iteration budget in its inconsistent-linearisation mode: fail fast instead.
        failure = problem.first_step_infeasibility()
        iterations = 0
        if failure is None:
            outcome = self._minimise(problem, guess, analytic_gradients, start)
            if isinstance(outcome, MpcSolution):
                return outcome
            failure, iterations = outcome

        fallback: Fallback
        if guess is not None:
            fallback, inputs = "shifted_previous", self.limit_jerk(guess)
        else:
            fallback, inputs = "braking", self.braking_inputs(x0_arr)
        logger.warning("MPC solve failed (%s); using the %s fallback", failure, fallback)
        states = problem.predict(inputs)
        return MpcSolution(
            inputs=inputs,
            states=states,
            cost=problem.cost(inputs.ravel()),
            success=False,
            status=f"{failure}; fallback: {fallback}",
            iterations=iterations,
            solve_time_s=time.perf_counter() - start,
            fallback=fallback,
            max_violation=problem.max_violation(inputs, states),
        )

    def _minimise(
        self,
        problem: MpcProblem,
        guess: np.ndarray | None,
        analytic_gradients: bool,
        start: float,
    ) -> MpcSolution | tuple[str, int]:
        """The minimiser's accepted solution (timed from ``start``, a ``perf_counter``
        reading), or (what went wrong, iterations)."""
        prm = self.parameters
        horizon = prm.horizon
        kwargs: dict[str, Any] = {
            "method": "SLSQP",
            "options": {"maxiter": prm.max_iterations, "ftol": prm.tolerance},
        }
        fun: Callable[[np.ndarray], Any] = problem.scaled_cost
        if analytic_gradients:
            # jac=True: the cost and its gradient come from one call, cached by scipy for
            # the gradient request at the same point (SLSQP asks for both at each iterate).
            fun = problem.scaled_cost_and_gradient
            kwargs["jac"] = True
            kwargs["constraints"] = {
                "type": "ineq",
                "fun": problem.scaled_constraints,
                "jac": problem.scaled_constraint_jacobian,
            }
        else:
            kwargs["constraints"] = {"type": "ineq", "fun": problem.scaled_constraints}
        x_init = (guess if guess is not None else np.zeros((horizon, INPUT_DIM))).ravel()
        x_init = x_init / self._scale

        try:
            result = self._minimizer(fun, x_init, **kwargs)
        except Exception as exc:  # any minimiser error must become a fallback, not a crash
            return f"minimizer raised {type(exc).__name__}: {exc}", 0
        iterations = _iterations(result)
        message = str(getattr(result, "message", ""))
        converged = bool(getattr(result, "success", False))
        try:
            solved = np.asarray(getattr(result, "x", np.nan), dtype=np.float64)
        except (TypeError, ValueError):
            solved = np.full(1, np.nan)
        if solved.size != horizon * INPUT_DIM or not mpc_kernels.all_finite(solved.reshape(-1)):
            return f"non-finite or malformed result ({message})", iterations
        # SLSQP satisfies |u| <= u_max to its tolerance; the controller gets it exactly.
        inputs, limited = self._limit_jerk((solved.ravel() * self._scale).reshape(-1, INPUT_DIM))
        states = problem.predict(inputs)
        reported = getattr(result, "fun", None)
        # On success SLSQP's last value is the cost at its x; recompute if the limit moved x.
        if converged and isinstance(reported, float) and not limited:
            cost = reported
        else:
            cost = problem.cost(inputs.ravel())
        if not (math.isfinite(cost) and mpc_kernels.all_finite(states.reshape(-1))):
            return f"non-finite cost or states ({message})", iterations
        violation = problem.max_violation(inputs, states)
        if violation > prm.constraint_tolerance:
            state = "converged" if converged else "did not converge"
            return (
                f"{state} ({message}) with constraint violation {violation:.3g} > "
                f"constraint_tolerance {prm.constraint_tolerance:.3g}",
                iterations,
            )
        return MpcSolution(
            inputs=inputs,
            states=states,
            cost=cost,
            success=converged,
            status=message,
            iterations=iterations,
            solve_time_s=time.perf_counter() - start,
            fallback=None,
            max_violation=violation,
        )

    def _warm_start(self, warm_start: Any) -> np.ndarray | None:
        if warm_start is None:
            return None
        guess = np.asarray(warm_start, dtype=np.float64)
        expected = (self.parameters.horizon, INPUT_DIM)
        if guess.shape != expected:
            raise ValueError(
                f"warm_start has shape {guess.shape}: expected {expected} jerk inputs "
                "[m/s^3]; use solver.shifted(previous) or None."
            )
        if not mpc_kernels.all_finite(guess.reshape(-1)):
            logger.warning("warm_start contains non-finite values; starting from zero jerk")
            return None
        return guess


@functools.cache
def _compile_kernels() -> None:
    """Compile (or load from numba's cache) the problem kernels once per process."""
    mpc_kernels.compile_kernels()
