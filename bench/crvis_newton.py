"""Baseline for the pose IK benchmark: the Newton-Raphson approach of CRVisToolkit, re-implemented.

What CRVisToolkit's NewtonRaphsonIkSolver (python/ik/solvers/nr.py, ContinuumRoboticsLab) does, as
read there, written here from that description (no code taken):
- joints are each segment's curvature-vector twist xi = (w1, w2) (the segment turns about the
  axis (w1, w2, 0) of its base frame by |xi|; in this project's (u, v): w1 = -v, w2 = u);
- the error is the body twist vee(log(T^-1 T*)) of the full SE(3) pose (6 rows);
- the step is xi += pinv(J_body) vee, undamped, without joint limits (its clamping is off by
  default), from a start drawn independently of the target (its "normal" test cases);
- it stops when the twist error is small or after 100 iterations.
Tolerances here are this project's (1e-6 m, 1e-6 rad) so both solvers are judged alike; the
Jacobian is the analytic one of ChainModel.pose (CRVisToolkit's is analytic too) mapped to the
body frame.
"""

from __future__ import annotations

import math

import numpy as np

from tdcr.kinematics.chain import ChainModel

MAX_ITERATIONS = 100


def _hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def se3_log(rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    """Twist (w, v) with exp([w, v]^) = [R, p]: closed form, no scipy."""
    cosine = max(-1.0, min(1.0, 0.5 * (np.trace(rotation) - 1.0)))
    angle = math.acos(cosine)
    if angle < 1e-9:
        w = 0.5 * np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
                            rotation[1, 0] - rotation[0, 1]])
        return np.concatenate([w, position])
    if angle > math.pi - 1e-6:
        axis = np.sqrt(np.maximum((np.diag(rotation) + 1.0) / 2.0, 0.0))
        i = int(np.argmax(axis))
        axis = (rotation[:, i] + np.eye(3)[:, i]) / math.sqrt(2.0 * (1.0 + rotation[i, i]))
        w = angle * axis
    else:
        w = angle / (2.0 * math.sin(angle)) * np.array([rotation[2, 1] - rotation[1, 2],
                                                        rotation[0, 2] - rotation[2, 0],
                                                        rotation[1, 0] - rotation[0, 1]])
    wh = _hat(w)
    # V^-1 for the translation part of the SE(3) log.
    v_inv = np.eye(3) - 0.5 * wh + (1.0 / angle ** 2) * (
        1.0 - angle * math.sin(angle) / (2.0 * (1.0 - math.cos(angle)))) * (wh @ wh)
    return np.concatenate([w, v_inv @ position])


class CRVisNewton:
    """pinv-Newton on the body twist of the full pose, over the segments' curvature twists."""

    def __init__(self, robot, tolerance: float = 1e-6, angle_tolerance: float = 1e-6):
        self.model = ChainModel(robot)
        self.lengths = [seg.length for seg in robot.segments]
        self.tolerance = tolerance
        self.angle_tolerance = angle_tolerance

    def _q(self, xi: np.ndarray) -> list[float]:
        q = []
        for k, length in enumerate(self.lengths):
            w1, w2 = xi[2 * k], xi[2 * k + 1]
            q += [w2, -w1, length]
        return q

    def solve(self, target_rotation: np.ndarray, target_position: np.ndarray, start_xi: np.ndarray):
        """(solved, iterations, final q) from a start; no limits, as the original."""
        xi = np.array(start_xi, dtype=float)
        for iteration in range(MAX_ITERATIONS + 1):
            q = self._q(xi)
            p, r, jp, jw = self.model.pose(q)
            rotation = np.array(r).reshape(3, 3)
            position = np.array(p)
            error_position = np.linalg.norm(target_position - position)
            relative = rotation.T @ target_rotation
            error_angle = math.acos(max(-1.0, min(1.0, 0.5 * (np.trace(relative) - 1.0))))
            if error_position <= self.tolerance and error_angle <= self.angle_tolerance:
                return True, iteration, q
            if iteration == MAX_ITERATIONS or not np.all(np.isfinite(xi)):
                break
            twist = se3_log(relative, rotation.T @ (target_position - position))
            # Body Jacobian: the tip's body twist per joint, columns for (w1, w2) of each segment.
            columns = []
            for k in range(len(self.lengths)):
                iu, iv = 3 * k, 3 * k + 1
                for index, sign in ((iv, -1.0), (iu, 1.0)):  # d/dw1 = -d/dv, d/dw2 = d/du
                    columns.append(sign * np.concatenate([rotation.T @ np.array(jw[index]),
                                                          rotation.T @ np.array(jp[index])]))
            jacobian = np.array(columns).T
            xi = xi + np.linalg.pinv(jacobian) @ twist
        return False, MAX_ITERATIONS, self._q(xi)


def random_start(robot, rng: np.random.Generator) -> np.ndarray:
    """A start as CRVisToolkit's uniform generator draws one: bend angle and plane uniform per
    segment, independently of the target."""
    xi = []
    for seg in robot.segments:
        theta = rng.uniform(0.0, seg.max_curvature * seg.length)
        phi = rng.uniform(-math.pi, math.pi)
        u, v = theta * math.cos(phi), theta * math.sin(phi)
        xi += [-v, u]
    return np.array(xi)
