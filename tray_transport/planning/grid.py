"""The trajectory's affine maps: from the free accelerations to the states at any time.

The trajectory has H+1 waypoints x_i = [q_i, qd_i, qdd_i] a step t apart. Between waypoints the
jerk is constant, so

    qdd_{i+1} = qdd_i + t j_i,      j_i = (qdd_{i+1} - qdd_i) / t
    qd_{i+1}  = qd_i + t (qdd_i + qdd_{i+1}) / 2
    q_{i+1}   = q_i + t qd_i + t^2 (qdd_i / 3 + qdd_{i+1} / 6):

the joint trajectory controller's quintic through consecutive (q, qd, qdd) points reproduces
exactly this piecewise cubic, so what the planner checks is what the robot executes. The robot
starts and ends at rest (qd_0 = qdd_0 = qd_H = qdd_H = 0), so the free variables are
u = (qdd_1 ... qdd_{H-1}) (K = H-1 per joint) and every state is an affine map of u.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np


def per_joint(matrix: np.ndarray, n: int) -> np.ndarray:
    """kron(matrix, I_n): the same map for each of n joints, the joint index running fastest."""
    matrix = np.atleast_2d(matrix)
    rows, columns = matrix.shape
    blocks = np.zeros((rows, n, columns, n))
    joints = np.arange(n)
    blocks[:, joints, :, joints] = matrix
    return blocks.reshape(rows * n, columns * n)


@functools.lru_cache(maxsize=4)
def unit_step_maps(horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(acc, vel, pos) waypoint maps of `Grid` for t_step = 1 s (read-only, shared)."""
    k = horizon - 1
    acc = np.zeros((horizon + 1, k))
    acc[1:horizon] = np.eye(k)
    vel = np.zeros((horizon + 1, k))
    pos = np.zeros((horizon + 1, k))
    for i in range(horizon):
        vel[i + 1] = vel[i] + (acc[i] + acc[i + 1]) / 2
        pos[i + 1] = pos[i] + vel[i] + acc[i] / 3 + acc[i + 1] / 6
    for array in (acc, vel, pos):
        array.flags.writeable = False
    return acc, vel, pos


class Grid:
    """Affine maps from u (K free accelerations of one joint) to states at times s * t.

    For points s (in steps), q(s) = q0 + Eq[s] @ U, qd = Ev @ U, qdd = Ea @ U, with U (K, 6).
    The maps scale with the step: accelerations as t^0, velocities t, positions t^2, jerks 1/t.
    """

    def __init__(self, horizon: int, t_step: float):
        self.horizon, self.t = horizon, t_step
        self.acc, unit_vel, unit_pos = unit_step_maps(horizon)
        self.vel, self.pos = t_step * unit_vel, t_step**2 * unit_pos
        self.jerk = (self.acc[1:] - self.acc[:-1]) / t_step

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Eq, Ev, Ea) rows for points s (in steps, 0 <= s <= H)."""
        s = np.asarray(s, dtype=float)
        i = np.minimum(np.floor(s).astype(int), self.horizon - 1)
        tau = ((s - i) * self.t)[:, None]
        a0, a1, v0, q0 = self.acc[i], self.acc[i + 1], self.vel[i], self.pos[i]
        slope = (a1 - a0) / self.t
        eq = q0 + tau * v0 + tau**2 / 2 * a0 + tau**3 / 6 * slope
        ev = v0 + tau * a0 + tau**2 / 2 * slope
        ea = a0 + tau * slope
        return eq, ev, ea

    def states(self, q_start: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at the H+1 waypoints for the free accelerations u (K, 6)."""
        return q_start + self.pos @ u, self.vel @ u, self.acc @ u

    def at_cached(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`at(s)` from the maps at t_step = 1 s, cached per point set, scaled by t^2, t and 1."""
        unit_q, unit_v, unit_a = _unit_point_maps(self.horizon, np.asarray(s, dtype=float).tobytes())
        return self.t**2 * unit_q, self.t * unit_v, unit_a


@functools.lru_cache(maxsize=64)
def _unit_point_maps(horizon: int, points: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid(horizon, 1).at(points) (read-only): a search's t_steps share their constraint points."""
    maps = Grid(horizon, 1.0).at(np.frombuffer(points, dtype=float))
    for array in maps:
        array.flags.writeable = False
    return maps


@dataclasses.dataclass(frozen=True)
class UnitStep:
    """The SQP's matrices in the scaled accelerations w = u / a_max at t_step = 1 s.

    Jerk rows go as 1/t, waypoint positions as t^2 and velocities as t, so at t_step t the
    jerk Hessian is hessian_jerk / t^2 and the position Gram matrix position_gram * t^4. The
    goal and rest rows are E(t) = diag(t^2 I, t I) E_1: every E(t) has the null space of
    E_1, spanned by the orthonormal columns of null_basis (E_1' = goal_q goal_r).
    """

    goal_rows: np.ndarray  # E_1 (2n, K n): final positions, then final velocities
    goal_q: np.ndarray
    goal_r: np.ndarray
    null_basis: np.ndarray  # Z (K n, K n - 2n)
    jerk_rows: np.ndarray  # (H n, K n), jerk in rad/s^3 per unit w
    hessian_jerk: np.ndarray  # of sum((jerk / j_max)^2)
    position_gram: np.ndarray  # P' P, P the waypoint positions 1..H-1 per unit w
    reduced_hessian_jerk: np.ndarray  # Z' hessian_jerk Z
    reduced_position_gram: np.ndarray  # Z' P' P Z

    @classmethod
    def build(cls, horizon: int, n: int, acceleration_limit: float, jerk_limit: float) -> UnitStep:
        grid = Grid(horizon, 1.0)
        scale = np.tile(acceleration_limit * np.ones(n), horizon - 1)
        goal_rows = np.vstack([per_joint(grid.pos[horizon], n), per_joint(grid.vel[horizon], n)]) * scale
        q_factor, r_factor = np.linalg.qr(goal_rows.T, mode="complete")
        basis = q_factor[:, 2 * n :]
        jerk_rows = per_joint(grid.jerk, n) * scale
        hessian_jerk = 2.0 * jerk_rows.T @ jerk_rows / jerk_limit**2
        positions = per_joint(grid.pos[1:horizon], n) * scale
        reduced_positions = positions @ basis
        return cls(
            goal_rows,
            q_factor[:, : 2 * n],
            r_factor[: 2 * n],
            basis,
            jerk_rows,
            hessian_jerk,
            positions.T @ positions,
            basis.T @ hessian_jerk @ basis,
            reduced_positions.T @ reduced_positions,
        )

    @staticmethod
    @functools.lru_cache(maxsize=8)
    def cached(horizon: int, n: int, acceleration_limit: float, jerk_limit: float) -> UnitStep:
        """`build`, once per horizon, joint count and limits (100+ ms on a loaded machine)."""
        return UnitStep.build(horizon, n, acceleration_limit, jerk_limit)
