"""
The joint torques of the J^T walking controller, from its wrench and joint targets.

Steps 3 to 5 of robot.walking_controller, in scalar code (the control tick's
cost): the stance legs apply the foot wrench w, tau = -J^T w plus the gravity
of the leg links (:func:`leg_static_torques`), with joint damping; the swing
legs follow their IK joint targets by PD with the same gravity compensation;
the trunk joints are held upright by PD plus the gravity of the links above
them. All torques are clipped to the URDF effort limits.
"""

from typing import List, Tuple

import numpy as np

from zmp_lqr_ros.robot.model import (
    ACTUATED_JOINTS, GRAVITY, LEG_SLICE, RobotModel, SIDES, TRUNK_JOINTS)


def trunk_gravity_arms(model: RobotModel) -> List[Tuple[tuple, tuple, float]]:
    """
    Return, per trunk joint, the COM arm and axis (pelvis frame, zero posture) and mass.

    The arm is from the joint's child link origin to the COM of the links
    above that joint: the upper-body gravity moments for the back and neck.
    """
    trunk = []
    for name in TRUNK_JOINTS:
        joint = model.joint(name)
        links = model.subtree_links(joint.child)
        mass = sum(model.links[n].mass for n in links)
        com = sum(model.links[n].mass * (model.link_origin_zero(n) + model.links[n].com)
                  for n in links) / mass
        trunk.append((com - model.link_origin_zero(joint.child), np.array(joint.axis), mass))
    return [(tuple(arm.tolist()), tuple(axis.tolist()), float(mass))
            for arm, axis, mass in trunk]


def leg_static_torques(leg, q, p0, r0, wrench):
    """
    Return the leg torques that hold its links against gravity and apply a foot wrench.

    tau_j = -a_j . [sum over the links distal to joint j of (c_l - p_j) x m_l g
    + (c - p_j) x f + m] for the ground wrench (f at point c, moment m) on
    the foot, i.e. tau = -J^T w plus gravity compensation (scalar code).
    """
    positions, axes, coms, _, _ = leg.frame_tuples(q, p0, r0)
    out = [0.0] * 6
    cwx = cwy = ws = 0.0
    if wrench is not None:
        fx, fy, fz, nx, ny, nz, cx, cy, cz = wrench
    for j in range(5, -1, -1):
        w = -GRAVITY * leg._masses[j]       # link j is the child of joint j
        com = coms[j]
        cwx += com[0] * w
        cwy += com[1] * w
        ws += w
        px, py, pz = positions[j]
        mx = cwy - py * ws
        my = px * ws - cwx
        mz = 0.0
        if wrench is not None:
            rx, ry, rz = cx - px, cy - py, cz - pz
            mx += ry * fz - rz * fy + nx
            my += rz * fx - rx * fz + ny
            mz += rx * fy - ry * fx + nz
        ax, ay, az = axes[j]
        out[j] = -(ax * mx + ay * my + az * mz)
    return out


class JointTorques:
    """The torque stage: trunk PD and gravity, swing-leg PD, stance legs -J^T w."""

    def __init__(self, model: RobotModel, legs, gains, efforts: np.ndarray):
        """Precompute the trunk gravity arms; ``legs`` are the LegKinematics per side."""
        self.legs = legs
        self.efforts = efforts
        self._trunk_tuples = trunk_gravity_arms(model)
        self.set_gains(gains)

    def set_gains(self, gains) -> None:
        """Cache the joint gains of a ControllerGains as float lists for the scalar code."""
        g = gains
        self._trunk_kp = [float(v) for v in g.trunk_kp]
        self._trunk_kd = [float(v) for v in g.trunk_kd]
        self._swing_kp = [float(v) for v in g.swing_kp]
        self._swing_kd = [float(v) for v in g.swing_kd]
        self._stance_kd = [float(v) for v in g.stance_kd]

    def __call__(self, state, q_des, qd_des, support, points, shares, force, moment
                 ) -> np.ndarray:
        """Return the joint torques, clipped to the effort limits (scalar code)."""
        q, qd = state.q.tolist(), state.qd.tolist()
        qdes, qddes = q_des.tolist(), qd_des.tolist()
        r0 = tuple(state.pelvis_rotation.ravel().tolist())
        p0 = tuple(state.pelvis_position.tolist())
        tau = [0.0] * len(ACTUATED_JOINTS)
        # trunk: PD to upright plus the gravity of the links above each joint
        for i, (arm, axis, mass) in enumerate(self._trunk_tuples):
            ax, ay = r0[0] * arm[0] + r0[1] * arm[1] + r0[2] * arm[2], \
                r0[3] * arm[0] + r0[4] * arm[1] + r0[5] * arm[2]
            wx, wy = r0[0] * axis[0] + r0[1] * axis[1] + r0[2] * axis[2], \
                r0[3] * axis[0] + r0[4] * axis[1] + r0[5] * axis[2]
            tau[i] = (self._trunk_kp[i] * (qdes[i] - q[i]) + self._trunk_kd[i] * (qddes[i] - qd[i])
                      + mass * GRAVITY * (wx * ay - wy * ax))
        force_l, moment_l = force.tolist(), moment.tolist()
        for side in SIDES:
            sl = LEG_SLICE[side]
            start = sl.start
            wrench = None
            if side in support:
                share = shares.get(side, 0.0)
                if share > 0.0:
                    wrench = [share * v for v in force_l] + [share * v for v in moment_l] + \
                        points[side].tolist()
                kd = self._stance_kd
                pd = [-kd[j] * qd[start + j] for j in range(6)]
            else:
                kp, kd = self._swing_kp, self._swing_kd
                pd = [kp[j] * (qdes[start + j] - q[start + j])
                      + kd[j] * (qddes[start + j] - qd[start + j]) for j in range(6)]
            static = leg_static_torques(self.legs[side], q[sl], p0, r0, wrench)
            for j in range(6):
                tau[start + j] = pd[j] + static[j]
        return np.clip(np.array(tau), -self.efforts, self.efforts)
