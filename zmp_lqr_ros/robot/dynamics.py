"""
Rigid-body dynamics of the Atlas-like robot from Pinocchio, for the whole-body QP.

The package's URDF is loaded with a free-flyer root at the URDF pelvis frame.
Pinocchio's generalized velocity is v = [v_o; w; qd]: v_o is the velocity of
the pelvis frame origin and w the pelvis angular velocity, both in the
PELVIS (local) frame, then the 16 joint rates. The simulator's RobotState
carries PyBullet's base twist instead: the world-frame velocity of the
pelvis COM (the base inertial frame, offset from the URDF pelvis origin by
the pelvis link's inertial origin) and the world-frame angular velocity.
:meth:`WholeBodyDynamics.update` converts one into the other:
w = R^T w_world, v_o = R^T (v_com - w_world x R c_pelvis).

After ``update(state)`` the attributes hold, in that convention (nv = 22):
``M`` (nv, nv) mass matrix, ``h`` (nv,) bias forces (Coriolis, centrifugal
and gravity: M vd + h = S^T tau + J_c^T f), ``com``/``com_velocity`` (3,),
``J_com`` (3, nv) and ``com_drift`` = Jdot_com v (3,), and per sole frame
``sole_jacobian[side]`` (6, nv) (linear rows first, world-aligned axes at
the sole centre), ``sole_drift[side]`` = Jdot v (6,) (classical
acceleration of the sole at vd = 0), ``sole_position``/``sole_rotation``.
The same for the pelvis frame (``pelvis_jacobian``, ``pelvis_drift``).
The actuated joints occupy ``joint_v`` (a slice of v) in ACTUATED_JOINTS order;
``idx_q`` / ``idx_v`` index them in q and v, ``sole_frames`` are the soles'
frame ids (estimation.kinematics.PinocchioKinematics uses the same model).
"""

from typing import Dict, Optional

import numpy as np
import pinocchio as pin

from zmp_lqr_ros.resources import urdf_path
from zmp_lqr_ros.robot.model import ACTUATED_JOINTS, load_model, SIDES, SOLE_LINKS
from zmp_lqr_ros.robot.rotations import matrix_to_quat

WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class WholeBodyDynamics:
    """Pinocchio model of the robot and its terms at the last ``update`` state."""

    def __init__(self, urdf: Optional[str] = None):
        """Build the free-flyer model of the URDF (default: the package's)."""
        path = str(urdf or urdf_path())
        self.model = pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        self.nq, self.nv = self.model.nq, self.model.nv
        self.total_mass = float(pin.computeTotalMass(self.model))
        robot = load_model(urdf) if urdf else load_model()
        self.base_com_offset = np.array(robot.links[robot.root].com)
        ids = [self.model.getJointId(name) for name in ACTUATED_JOINTS]
        if any(i >= self.model.njoints for i in ids):
            raise ValueError(f'URDF {path} lacks some of {ACTUATED_JOINTS}')
        self.idx_q = np.array([self.model.joints[i].idx_q for i in ids])
        self.idx_v = np.array([self.model.joints[i].idx_v for i in ids])
        first = int(self.idx_v[0])
        if not np.array_equal(self.idx_v, np.arange(first, first + len(ids))):
            raise ValueError('actuated joints must be contiguous in the Pinocchio model')
        self.joint_v = slice(first, first + len(ids))
        self.effort_limits = robot.efforts()
        self.sole_frames = {side: self.model.getFrameId(SOLE_LINKS[side]) for side in SIDES}
        self._pelvis_frame = self.model.getFrameId(robot.root)
        self.q = pin.neutral(self.model)
        self.v = np.zeros(self.nv)
        self._zero_v = np.zeros(self.nv)
        self.M = np.zeros((self.nv, self.nv))
        self.h = np.zeros(self.nv)
        self.com = np.zeros(3)
        self.com_velocity = np.zeros(3)
        self.J_com = np.zeros((3, self.nv))
        self.com_drift = np.zeros(3)
        self.sole_jacobian: Dict[str, np.ndarray] = {}
        self.sole_drift: Dict[str, np.ndarray] = {}
        self.sole_position: Dict[str, np.ndarray] = {}
        self.sole_rotation: Dict[str, np.ndarray] = {}
        self.pelvis_jacobian = np.zeros((6, self.nv))
        self.pelvis_drift = np.zeros(6)

    def set_state(self, state) -> None:
        """Set q and v (Pinocchio convention) from a simulator RobotState."""
        rot = np.asarray(state.pelvis_rotation, dtype=float)
        omega_world = np.asarray(state.pelvis_angular_velocity, dtype=float)
        wx, wy, wz = omega_world
        cx, cy, cz = rot @ self.base_com_offset
        origin_velocity = np.asarray(state.pelvis_velocity, dtype=float) - (
            wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx)    # - w x (R c)
        self.q[:3] = state.pelvis_position
        self.q[3:7] = matrix_to_quat(rot)               # x, y, z, w
        self.q[self.idx_q] = state.q
        self.v[:3] = rot.T @ origin_velocity
        self.v[3:6] = rot.T @ omega_world
        self.v[self.idx_v] = state.qd

    def update(self, state) -> None:
        """Compute every term at a RobotState (about 30 us)."""
        self.set_state(state)
        self.compute()

    def compute(self) -> None:
        """Compute every term at the current ``q`` and ``v``."""
        model, data, q, v = self.model, self.data, self.q, self.v
        pin.computeAllTerms(model, data, q, v)
        self.M[:] = data.M              # full and symmetric in Pinocchio 4 (the test checks)
        self.h[:] = data.nle
        self.J_com[:] = data.Jcom
        # the COM from its subtree sums (reading data.com[0] converts the whole list)
        self.com[:] = pin.centerOfMass(model, data, pin.KinematicLevel.POSITION, False)
        np.dot(self.J_com, v, out=self.com_velocity)
        pin.updateFramePlacements(model, data)
        for side, frame in self.sole_frames.items():
            self.sole_jacobian[side] = pin.getFrameJacobian(model, data, frame, WORLD_ALIGNED)
            placement = data.oMf[frame]
            self.sole_position[side] = placement.translation.copy()
            self.sole_rotation[side] = placement.rotation.copy()
        self.pelvis_jacobian[:] = pin.getFrameJacobian(model, data, self._pelvis_frame,
                                                       WORLD_ALIGNED)
        # drifts Jdot v: the accelerations at vd = 0 (one more kinematics pass)
        pin.forwardKinematics(model, data, q, v, self._zero_v)
        for side, frame in self.sole_frames.items():
            acc = pin.getFrameClassicalAcceleration(model, data, frame, WORLD_ALIGNED)
            self.sole_drift[side] = np.concatenate([acc.linear, acc.angular])
        acc = pin.getFrameClassicalAcceleration(model, data, self._pelvis_frame, WORLD_ALIGNED)
        self.pelvis_drift[:3] = acc.linear
        self.pelvis_drift[3:] = acc.angular
        pin.centerOfMass(model, data, pin.KinematicLevel.ACCELERATION, False)
        self.com_drift[:] = data.acom[0]

    def joint_torques(self, vd: np.ndarray, generalized_force: np.ndarray) -> np.ndarray:
        """Return tau (ACTUATED_JOINTS order) from the actuated rows of M vd + h = S^T tau + f."""
        rows = self.joint_v
        return self.M[rows] @ vd + self.h[rows] - generalized_force[rows]
