"""
Kinematics the state estimator needs, in the pelvis frame: sole poses, COM and its rate.

Two implementations of one interface (``evaluate(q, qd)`` ->
:class:`PelvisFrameKinematics`), tested against each other:

- :class:`PinocchioKinematics`, the estimator's default: Pinocchio's forward
  kinematics on the free-flyer model of robot.dynamics with the base held at
  the origin, at rest (about 4 us a call, against 50 us for the one below);
- :class:`EstimatorKinematics`, the analytic reference: the leg chains of
  :mod:`zmp_lqr_ros.robot.leg_ik` and, for the upper body,
  :class:`TrunkKinematics`: the links above the hips moved by the measured
  trunk joints (TRUNK_JOINTS). The J^T controller holds those at zero, but
  the QP tilts the trunk (hip strategy, up to 0.2 rad on back_bky over a
  4-step walk), which moves the COM by several cm. It leaves out the 1 g
  sole frames, which Pinocchio (and PyBullet) count: the COMs differ by
  about 1e-5 m.
"""

from typing import Dict, NamedTuple, Tuple

import numpy as np

from zmp_lqr_ros.robot.leg_ik import BodyKinematics
from zmp_lqr_ros.robot.model import LEG_SLICE, RobotModel, SIDE_PREFIX, SIDES, TRUNK_JOINTS
from zmp_lqr_ros.robot.tuple_math import (
    axis_rotation, rotate, rotation_product, ROTATION_IDENTITY, vector_scaled, vector_sum)

TRUNK_SLICE = slice(0, len(TRUNK_JOINTS))


class TrunkKinematics:
    """
    The links above the hips on the trunk joints: their first mass moment in the pelvis frame.

    Rigid bodies: the pelvis and the child link of each trunk joint, each with
    the links welded to it by fixed joints (the arms to utorso). URDF joint
    frames are parallel to their parent's at zero (no rpy), as
    ``RobotModel.link_origin_zero`` assumes.
    """

    def __init__(self, model: RobotModel):
        """Group the upper-body links into the bodies the trunk joints move."""
        self.joints = [model.joint(name) for name in TRUNK_JOINTS]
        body_of_link = {model.root: -1}
        for index, joint in enumerate(self.joints):
            body_of_link[joint.child] = index
        leg_links = set()
        for side in SIDES:
            leg_links.update(model.subtree_links(f'{SIDE_PREFIX[side]}_uglut'))
        parents = {j.child: j for j in model.joints.values()}
        count = len(self.joints) + 1            # the pelvis is row 0, joint i's child row i + 1
        self.masses = np.zeros(count)
        self.moments = np.zeros((count, 3))     # sum m c in each body's own frame
        for name, link in model.links.items():
            if name in leg_links:
                continue
            offset, current = np.array(link.com, dtype=float), name
            while current not in body_of_link:
                joint = parents[current]
                if joint.kind != 'fixed':
                    raise ValueError(f'upper-body joint {joint.name} is neither fixed nor '
                                     f'in TRUNK_JOINTS')
                offset += joint.origin
                current = joint.parent
            row = body_of_link[current] + 1
            self.masses[row] += link.mass
            self.moments[row] += link.mass * offset
        self.mass = float(self.masses.sum())
        self._parent_row = [body_of_link[j.parent] + 1 for j in self.joints]
        if any(parent > index for index, parent in enumerate(self._parent_row)):
            raise ValueError('TRUNK_JOINTS must list each joint after its parent')
        # the bodies below each joint (itself included): the rows whose chain passes through it
        self._distal = []
        for index in range(len(self.joints)):
            rows = [index + 1]
            for other in range(index + 1, len(self.joints)):
                if self._parent_row[other] in rows:
                    rows.append(other + 1)
            self._distal.append(rows)
        # the per-tick data as plain tuples (evaluate works on floats)
        self._origins = [tuple(float(v) for v in j.origin) for j in self.joints]
        self._axes = [tuple(float(v) for v in j.axis) for j in self.joints]
        self._mass_list = self.masses.tolist()
        self._moment_list = [tuple(m) for m in self.moments.tolist()]

    def evaluate(self, q: np.ndarray, qd: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """
        Return the upper body's sum m c (3,) and its rate (3,) at trunk joints q, qd.

        Rate: sum over the joints j of a_j x (sum_{l >= j} m_l c_l - m_{>= j} p_j) qd_j
        (axis a_j through p_j, in the pelvis frame). Plain-float arithmetic on
        tuples: it runs every control tick, and numpy's per-call cost on 3-vectors
        is most of the time here.
        """
        rotations = [ROTATION_IDENTITY]
        origins = [(0.0, 0.0, 0.0)]
        pivots, axes = [], []
        for index, (origin, axis) in enumerate(zip(self._origins, self._axes)):
            parent = self._parent_row[index]
            rot = rotations[parent]
            pivots.append(vector_sum(origins[parent], rotate(rot, origin)))
            axes.append(rotate(rot, axis))
            rotations.append(rotation_product(rot, axis_rotation(axis, float(q[index]))))
            origins.append(pivots[-1])
        moments = [vector_sum(vector_scaled(mass, origin), rotate(rot, moment))
                   for mass, origin, rot, moment
                   in zip(self._mass_list, origins, rotations, self._moment_list)]
        rx = ry = rz = 0.0
        for index, rows in enumerate(self._distal):
            px, py, pz = pivots[index]
            lx = ly = lz = 0.0
            for row in rows:
                m, (cx, cy, cz) = self._mass_list[row], moments[row]
                lx += cx - m * px
                ly += cy - m * py
                lz += cz - m * pz
            (ax, ay, az), w = axes[index], float(qd[index])
            rx += (ay * lz - az * ly) * w
            ry += (az * lx - ax * lz) * w
            rz += (ax * ly - ay * lx) * w
        total = [sum(c) for c in zip(*moments)]
        return np.array(total), np.array([rx, ry, rz])


class PelvisFrameKinematics(NamedTuple):
    """Sole poses and the whole-body COM with its rate, all in the pelvis frame."""

    sole_positions: Dict[str, np.ndarray]
    sole_rotations: Dict[str, np.ndarray]
    com: np.ndarray             # (3,)
    com_rate: np.ndarray        # (3,) d/dt of com from the joint velocities


class PinocchioKinematics:
    """The pelvis-frame kinematics from Pinocchio: forward kinematics with the base at rest."""

    def __init__(self, dynamics=None):
        """Use the model of a robot.dynamics.WholeBodyDynamics (default: the package's URDF)."""
        import pinocchio   # the sim extra, as the QP controller's dynamics
        from zmp_lqr_ros.robot.dynamics import WholeBodyDynamics
        self._pin = pinocchio
        dynamics = dynamics or WholeBodyDynamics()
        self.model = dynamics.model
        self.data = self.model.createData()     # its own: the controller keeps its data
        self._idx_q, self._idx_v = dynamics.idx_q, dynamics.idx_v
        self._frames = dynamics.sole_frames
        self._velocity_level = pinocchio.KinematicLevel.VELOCITY
        # the base at the origin, still: world quantities are pelvis-frame ones
        self._q = pinocchio.neutral(self.model)
        self._v = np.zeros(self.model.nv)

    def evaluate(self, q: np.ndarray, qd: np.ndarray) -> PelvisFrameKinematics:
        """Return the pelvis-frame kinematics at joint positions q and velocities qd."""
        pin, model, data = self._pin, self.model, self.data
        self._q[self._idx_q] = q
        self._v[self._idx_v] = qd
        pin.forwardKinematics(model, data, self._q, self._v)
        soles, rotations = {}, {}
        for side, frame in self._frames.items():
            placement = pin.updateFramePlacement(model, data, frame)
            soles[side] = placement.translation.copy()
            rotations[side] = placement.rotation.copy()
        com = pin.centerOfMass(model, data, self._velocity_level, False).copy()
        return PelvisFrameKinematics(soles, rotations, com, data.vcom[0].copy())


class EstimatorKinematics:
    """Leg forward kinematics and the COM Jacobian of the leg joints (the analytic reference)."""

    def __init__(self, kinematics: BodyKinematics = None):
        """Use the given body kinematics (default: the package's URDF)."""
        self.body = kinematics or BodyKinematics()
        self.trunk = TrunkKinematics(self.body.model)
        # the mass com_in_pelvis divides by (the massless-in-practice sole frames aside)
        self.total_mass = self.body.upper_mass + sum(leg.mass for leg in self.body.legs.values())

    def evaluate(self, q: np.ndarray, qd: np.ndarray) -> PelvisFrameKinematics:
        """
        Return the pelvis-frame kinematics at joint positions q and velocities qd.

        The upper body on the measured trunk joints (TrunkKinematics). COM
        rate: its rate plus, for the leg joints j, (a_j x (sum_{l >= j}
        m_l c_l - m_{>=j} p_j)) qd_j / M, the links l >= j being those distal
        to joint j (axis a_j through p_j).
        """
        body = self.body
        q_list, qd_list = q.tolist(), qd.tolist()
        upper, upper_rate = self.trunk.evaluate(q[TRUNK_SLICE], qd[TRUNK_SLICE])
        mx, my, mz = upper.tolist()
        rx, ry, rz = upper_rate.tolist()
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
