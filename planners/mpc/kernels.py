"""Compiled evaluation of the MPC problem of :mod:`planners.mpc.problem`.

SLSQP calls the cost, its gradient, the constraints and their Jacobian about 20 times per
solve, and the finite-difference baseline calls the cost and the constraints about 400
times. Each is a few thousand floating-point operations on arrays of 60 numbers; written
as numpy expressions they cost 20-60 us per call, nearly all of it in per-operation
overhead. These kernels do each in one compiled pass, for both the analytic solver and
the finite-difference baseline alike.

Shared layout (P = horizon, M = obstacle points):

- ``u`` (P, 3): the jerk inputs ``u_0..u_{P-1}`` [m/s^3], world axes.
- ``free`` (P, 9): the free response ``x_1..x_P`` of the model from ``x0`` with zero jerk,
  ``[p, v, a]``, positions relative to ``x0``'s position [m, m/s, m/s^2].
- ``gains`` (3, P, P, 3): ``gains[b, k, j, i] = d x_{k+1} / d u_j`` on axis ``i`` for the
  block ``b`` = 0 position, 1 velocity, 2 acceleration. The model acts on each axis
  separately and is causal, so this is all of ``Gamma``: entries with ``j > k`` are 0 and
  are never read.
- ``reference`` (P, 3) and ``obstacles`` (M, 3): world-frame points [m] relative to
  ``x0``'s position (small differences keep the distances accurate).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

# Smooths |p - o| at p == o so the collision gradient stays finite [m].
DISTANCE_EPS = 1e-6


@njit(cache=True)
def _state_block(
    u: np.ndarray, free: np.ndarray, gains: np.ndarray, block: int, k: int
) -> tuple[float, float, float]:
    """Position, velocity or acceleration (``block`` 0, 1, 2) of ``x_{k+1}`` for ``u``."""
    x = free[k, 3 * block]
    y = free[k, 3 * block + 1]
    z = free[k, 3 * block + 2]
    for j in range(k + 1):
        x += gains[block, k, j, 0] * u[j, 0]
        y += gains[block, k, j, 1] * u[j, 1]
        z += gains[block, k, j, 2] * u[j, 2]
    return x, y, z


@njit(cache=True)
def _logistic(logit: float) -> float:
    """``1 / (1 + exp(-logit))``, without overflow for either sign."""
    if logit >= 0.0:
        return 1.0 / (1.0 + math.exp(-logit))
    e = math.exp(logit)
    return e / (1.0 + e)


@njit(cache=True)
def _offset(
    px: float, py: float, pz: float, obstacles: np.ndarray, m: int, vertical: float
) -> tuple[float, float, float, float]:
    """``p - o_m`` with its vertical part weighted by ``vertical`` (1 for points, 0 for
    vertical columns), and its smoothed length ``sqrt(|.|^2 + eps^2)`` [m]."""
    dx = px - obstacles[m, 0]
    dy = py - obstacles[m, 1]
    dz = (pz - obstacles[m, 2]) * vertical
    return dx, dy, dz, math.sqrt(dx * dx + dy * dy + dz * dz + DISTANCE_EPS * DISTANCE_EPS)


@njit(cache=True)
def _collision(
    px: float,
    py: float,
    pz: float,
    obstacles: np.ndarray,
    kappa: float,
    d_safe: float,
    vertical: float,
) -> float:
    """``sum_j sigma(kappa (d_safe - |p - o_j|))`` over the obstacle points, distances as
    in :func:`_offset`."""
    sigmas = 0.0
    for m in range(obstacles.shape[0]):
        distance = _offset(px, py, pz, obstacles, m, vertical)[3]
        sigmas += _logistic(kappa * (d_safe - distance))
    return sigmas


@njit(cache=True)
def _collision_and_gradient(
    px: float,
    py: float,
    pz: float,
    obstacles: np.ndarray,
    kappa: float,
    d_safe: float,
    vertical: float,
) -> tuple[float, float, float, float]:
    """:func:`_collision` and its gradient with respect to ``p``, using
    ``d sigma / d p = -kappa sigma (1 - sigma) (p - o) / |p - o|``."""
    sigmas = cx = cy = cz = 0.0
    for m in range(obstacles.shape[0]):
        dx, dy, dz, distance = _offset(px, py, pz, obstacles, m, vertical)
        sigma = _logistic(kappa * (d_safe - distance))
        sigmas += sigma
        factor = -kappa * sigma * (1.0 - sigma) / distance
        cx += factor * dx
        cy += factor * dy
        cz += factor * dz
    return sigmas, cx, cy, cz


@njit(cache=True)
def cost(
    u: np.ndarray,
    free: np.ndarray,
    gains: np.ndarray,
    reference: np.ndarray,
    obstacles: np.ndarray,
    weights: np.ndarray,
    gradient: np.ndarray,
    with_gradient: bool,
) -> float:
    """``J = J_t + J_s + J_c + J_j`` of ``u`` and, if ``with_gradient``, ``dJ/du`` into
    ``gradient`` (P, 3).

    ``weights`` (8,) is ``[w_t, w_s, v_ref^2, w_c, kappa, d_safe, w_j, vertical]`` (see
    :class:`planners.mpc.problem.MpcParameters` for their units; ``vertical`` is 1 for
    obstacle points, 0 for vertical columns). The collision term is :func:`_collision`
    per step.
    """
    horizon = u.shape[0]
    w_t, w_s, v_ref2 = weights[0], weights[1], weights[2]
    w_c, kappa, d_safe, w_j, vertical = weights[3], weights[4], weights[5], weights[6], weights[7]
    # dJ/dp_k and dJ/dv_k, chained through the gains at the end.
    d_position = np.empty((horizon, 3))
    d_velocity = np.empty((horizon, 3))
    total = 0.0
    for k in range(horizon):
        px, py, pz = _state_block(u, free, gains, 0, k)
        vx, vy, vz = _state_block(u, free, gains, 1, k)
        ex = px - reference[k, 0]
        ey = py - reference[k, 1]
        ez = pz - reference[k, 2]
        total += w_t * (ex * ex + ey * ey + ez * ez)
        excess = vx * vx + vy * vy + vz * vz - v_ref2
        total += w_s * excess * excess
        if with_gradient:
            sigmas, cx, cy, cz = _collision_and_gradient(
                px, py, pz, obstacles, kappa, d_safe, vertical
            )
        else:
            sigmas = _collision(px, py, pz, obstacles, kappa, d_safe, vertical)
        total += w_c * sigmas
        if with_gradient:
            d_position[k, 0] = 2.0 * w_t * ex + w_c * cx
            d_position[k, 1] = 2.0 * w_t * ey + w_c * cy
            d_position[k, 2] = 2.0 * w_t * ez + w_c * cz
            d_velocity[k, 0] = 4.0 * w_s * excess * vx
            d_velocity[k, 1] = 4.0 * w_s * excess * vy
            d_velocity[k, 2] = 4.0 * w_s * excess * vz
    for j in range(horizon):
        for i in range(3):
            total += w_j * u[j, i] * u[j, i]
    if with_gradient:
        for j in range(horizon):
            for i in range(3):
                g = 2.0 * w_j * u[j, i]
                for k in range(j, horizon):
                    g += gains[0, k, j, i] * d_position[k, i] + gains[1, k, j, i] * d_velocity[k, i]
                gradient[j, i] = g
    return total


@njit(cache=True)
def constraints(
    u: np.ndarray,
    scale: np.ndarray,
    free: np.ndarray,
    gains: np.ndarray,
    limits: np.ndarray,
    values: np.ndarray,
    jacobian: np.ndarray,
    with_jacobian: bool,
) -> None:
    """The constraints of ``u`` into ``values`` (3P,), feasible where >= 0::

        [v_max^2 - |v_k|^2 (k = 1..P), a_max^2 - |a_k|^2 (k = 1..P),
         u_max^2 - |u_j|^2 (j = 0..P-1)]

    and, if ``with_jacobian``, their derivatives into ``jacobian`` (3P, 3P) with respect
    to ``z = u / scale`` (pass ``scale`` = 1 for ``u`` itself), column ``3 j + i`` for
    component ``i`` of ``u_j``. ``limits`` is ``[v_max, a_max, u_max]``."""
    horizon = u.shape[0]
    n_u = 3 * horizon
    for block, bound, offset in ((1, limits[0], 0), (2, limits[1], horizon)):
        for k in range(horizon):
            x, y, z = _state_block(u, free, gains, block, k)
            row = offset + k
            values[row] = bound * bound - (x * x + y * y + z * z)
            if not with_jacobian:
                continue
            for j in range(k + 1):
                jacobian[row, 3 * j] = -2.0 * x * gains[block, k, j, 0] * scale[j, 0]
                jacobian[row, 3 * j + 1] = -2.0 * y * gains[block, k, j, 1] * scale[j, 1]
                jacobian[row, 3 * j + 2] = -2.0 * z * gains[block, k, j, 2] * scale[j, 2]
            for column in range(3 * (k + 1), n_u):
                jacobian[row, column] = 0.0
    for j in range(horizon):
        row = 2 * horizon + j
        values[row] = limits[2] * limits[2] - (u[j, 0] ** 2 + u[j, 1] ** 2 + u[j, 2] ** 2)
        if not with_jacobian:
            continue
        for column in range(n_u):
            jacobian[row, column] = 0.0
        for i in range(3):
            jacobian[row, 3 * j + i] = -2.0 * u[j, i] * scale[j, i]


class Evaluation(NamedTuple):
    """The buffers :func:`evaluate` fills at one point: ``gradient`` (P, 3) of the cost,
    the constraint ``values`` (3P,) and their ``jacobian`` (3P, 3P)."""

    gradient: np.ndarray
    values: np.ndarray
    jacobian: np.ndarray


@njit(cache=True)
def evaluate(
    z: np.ndarray,
    scale: np.ndarray,
    free: np.ndarray,
    gains: np.ndarray,
    reference: np.ndarray,
    obstacles: np.ndarray,
    weights: np.ndarray,
    limits: np.ndarray,
    out: Evaluation,
) -> float:
    """Everything SLSQP needs at one point, in one pass: the cost (returned), its gradient
    into ``out.gradient`` (P, 3), the constraints into ``out.values`` (3P,) and their
    Jacobian into ``out.jacobian`` (3P, 3P), all with respect to the scaled inputs ``z``
    (P, 3), where ``u = scale * z`` elementwise. ``limits`` as for :func:`constraints`,
    ``weights`` as for :func:`cost`."""
    horizon = z.shape[0]
    gradient = out.gradient
    u = scale * z
    total = cost(u, free, gains, reference, obstacles, weights, gradient, True)
    for j in range(horizon):
        for i in range(3):
            gradient[j, i] *= scale[j, i]
    constraints(u, scale, free, gains, limits, out.values, out.jacobian, True)
    return total


@njit(cache=True)
def free_response(phi: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """``free`` (P, 9) of the layout above: ``Phi x0`` (``phi`` (9P, 9), ``x0`` (9,)) with
    the positions taken relative to ``x0``'s."""
    horizon = phi.shape[0] // 9
    free = np.empty((horizon, 9))
    for k in range(horizon):
        for row in range(9):
            value = 0.0
            for col in range(9):
                value += phi[9 * k + row, col] * x0[col]
            free[k, row] = value - x0[row] if row < 3 else value
    return free


@njit(cache=True)
def predict(
    u: np.ndarray, free: np.ndarray, gains: np.ndarray, origin: np.ndarray, states: np.ndarray
) -> None:
    """The states ``x_1..x_P`` of ``u`` into ``states`` (P, 9), world frame: ``origin``
    (3,) is added back to the relative positions."""
    for k in range(u.shape[0]):
        for block in range(3):
            x, y, z = _state_block(u, free, gains, block, k)
            shift = block == 0
            states[k, 3 * block] = x + (origin[0] if shift else 0.0)
            states[k, 3 * block + 1] = y + (origin[1] if shift else 0.0)
            states[k, 3 * block + 2] = z + (origin[2] if shift else 0.0)


@njit(cache=True)
def max_violation(u: np.ndarray, states: np.ndarray, limits: np.ndarray) -> float:
    """Largest ``|v_k| - v_max``, ``|a_k| - a_max`` or ``|u_j| - u_max`` of ``u`` (P, 3)
    and its ``states`` (P, 9), in the bound's units; ``limits`` as for
    :func:`constraints`."""
    worst = -np.inf
    for k in range(u.shape[0]):
        speed = math.sqrt(states[k, 3] ** 2 + states[k, 4] ** 2 + states[k, 5] ** 2)
        acceleration = math.sqrt(states[k, 6] ** 2 + states[k, 7] ** 2 + states[k, 8] ** 2)
        jerk = math.sqrt(u[k, 0] ** 2 + u[k, 1] ** 2 + u[k, 2] ** 2)
        worst = max(worst, speed - limits[0], acceleration - limits[1], jerk - limits[2])
    return worst


@njit(cache=True)
def limit_norms(u: np.ndarray, limit: float) -> tuple[np.ndarray, bool]:
    """A copy of ``u`` (N, 3) with every row longer than ``limit`` scaled back to it, and
    whether any row was."""
    limited = u.copy()
    changed = False
    for k in range(u.shape[0]):
        norm = math.sqrt(u[k, 0] ** 2 + u[k, 1] ** 2 + u[k, 2] ** 2)
        if norm > limit:
            changed = True
            for i in range(3):
                limited[k, i] = u[k, i] * (limit / norm)
    return limited, changed


@njit(cache=True)
def within_reach(
    p_free: np.ndarray, obstacles: np.ndarray, reach: np.ndarray, cutoff: float, vertical: float
) -> np.ndarray:
    """(M,) mask of the obstacles closer than ``reach[k] + cutoff`` to some ``p_free[k]``.

    ``p_free`` (P, 3) is the free response, ``reach`` (P,) how far the jerk bound can move
    it by step k [m]; distances count the vertical offset with weight ``vertical`` as in
    :func:`cost`. Stops at the first step that is close enough, so the typical far point
    costs P distance checks and a near one only a few.
    """
    mask = np.zeros(obstacles.shape[0], dtype=np.bool_)
    for j in range(obstacles.shape[0]):
        for k in range(p_free.shape[0]):
            limit = reach[k] + cutoff
            dx = p_free[k, 0] - obstacles[j, 0]
            dy = p_free[k, 1] - obstacles[j, 1]
            dz = (p_free[k, 2] - obstacles[j, 2]) * vertical
            if limit > 0.0 and dx * dx + dy * dy + dz * dz < limit * limit:
                mask[j] = True
                break
    return mask


@njit(cache=True)
def all_finite(values) -> bool:
    """Whether every entry of the 1D float64 array ``values`` is finite (the solver's
    argument and result checks: ``np.isfinite(a).all()`` costs a few microseconds of
    ufunc set-up a call, and a solve makes seven)."""
    for value in values:  # noqa: SIM110 (numba compiles a loop, not all() of a generator)
        if not math.isfinite(value):
            return False
    return True


def compile_kernels() -> None:
    """Compile (or load from numba's cache) every kernel, so that a planner's first solve
    is timed like the others."""
    horizon = 1
    u = np.zeros((horizon, 3))
    free = np.zeros((horizon, 9))
    gains = np.zeros((3, horizon, horizon, 3))
    ones = np.ones((horizon, 3))
    points = np.ones((1, 3))
    cost(u, free, gains, np.zeros((horizon, 3)), points, np.ones(8), np.zeros((horizon, 3)), True)
    constraints(u, ones, free, gains, np.ones(3), np.zeros(3), np.zeros((3, 3)), True)
    out = Evaluation(np.zeros((horizon, 3)), np.zeros(3), np.zeros((3, 3), order="F"))
    evaluate(u, ones, free, gains, np.zeros((horizon, 3)), points, np.ones(8), np.ones(3), out)
    within_reach(np.zeros((1, 3)), points, np.ones(1), 1.0, 1.0)
    states = np.zeros((horizon, 9))
    free_response(np.eye(9), np.zeros(9))
    predict(u, free, gains, np.zeros(3), states)
    max_violation(u, states, np.ones(3))
    limit_norms(u, 1.0)
    all_finite(np.zeros(1))
