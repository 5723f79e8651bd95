"""
Kinematics the state estimator needs, in the pelvis frame: sole poses, COM and its rate.

Built on :mod:`zmp_lqr_ros.robot.leg_ik` (the analytic leg chains read from
the URDF). The upper body is rigid with the trunk joints at zero, as in
``BodyKinematics.com_in_pelvis`` (the controller holds them there).
"""

from typing import Dict, NamedTuple

import numpy as np

from zmp_lqr_ros.robot.leg_ik import BodyKinematics
from zmp_lqr_ros.robot.model import LEG_SLICE, SIDES


class PelvisFrameKinematics(NamedTuple):
    """Sole poses and the whole-body COM with its rate, all in the pelvis frame."""

    sole_positions: Dict[str, np.ndarray]
    sole_rotations: Dict[str, np.ndarray]
    com: np.ndarray             # (3,)
    com_rate: np.ndarray        # (3,) d/dt of com from the joint velocities


class EstimatorKinematics:
    """Leg forward kinematics and the COM Jacobian of the leg joints."""

    def __init__(self, kinematics: BodyKinematics = None):
        """Use the given body kinematics (default: the package's URDF)."""
        self.body = kinematics or BodyKinematics()
        # the mass com_in_pelvis divides by (the massless-in-practice sole frames aside)
        self.total_mass = self.body.upper_mass + sum(leg.mass for leg in self.body.legs.values())

    def evaluate(self, q: np.ndarray, qd: np.ndarray) -> PelvisFrameKinematics:
        """
        Return the pelvis-frame kinematics at joint positions q and velocities qd.

        COM rate: dc/dt = sum over the leg joints j of (a_j x (sum_{l >= j}
        m_l c_l - m_{>=j} p_j)) qd_j / M, the links l >= j being those distal
        to joint j (axis a_j through p_j).
        """
        body = self.body
        q_list, qd_list = q.tolist(), qd.tolist()
        mx, my, mz = (body.upper_mass * body.upper_com).tolist()
        rx = ry = rz = 0.0
        soles, rotations = {}, {}
        for side in SIDES:
            leg = body.legs[side]
            start = LEG_SLICE[side].start
            positions, axes, coms, sole, sole_rot = leg.frame_tuples(q_list[start:start + 6])
            soles[side] = np.array(sole)
            rotations[side] = np.array(sole_rot).reshape(3, 3)
            # from the foot up: the distal sums sum_{l >= j} m_l c_l and m_{>= j}
            dx = dy = dz = dm = 0.0
            for j in range(5, -1, -1):
                m = leg._masses[j]
                c = coms[j]
                dx += m * c[0]
                dy += m * c[1]
                dz += m * c[2]
                dm += m
                p, a, w = positions[j], axes[j], qd_list[start + j]
                lx, ly, lz = dx - dm * p[0], dy - dm * p[1], dz - dm * p[2]
                rx += (a[1] * lz - a[2] * ly) * w
                ry += (a[2] * lx - a[0] * lz) * w
                rz += (a[0] * ly - a[1] * lx) * w
            mx, my, mz = mx + dx, my + dy, mz + dz
        inv = 1.0 / self.total_mass
        return PelvisFrameKinematics(soles, rotations, np.array([mx * inv, my * inv, mz * inv]),
                                     np.array([rx * inv, ry * inv, rz * inv]))
