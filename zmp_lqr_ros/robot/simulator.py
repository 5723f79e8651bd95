"""
PyBullet simulation of the Atlas-like robot, without ROS.

Fixed-step physics (1 kHz by default) in DIRECT mode (``gui=True`` opens a
window), a free-floating robot on a flat ground plane (no constraint on the
base and no reset of its pose once walking), torque control of the 16
actuated joints within the URDF effort limits (PyBullet's default velocity
motors are disabled), and one batched read of the sensed state per tick:
joint states, pelvis pose and twist, whole-body COM position and velocity,
sole centre poses, per-foot contact wrenches with their centres of
pressure, and a fall detector. A lateral push is an external force on the
pelvis applied for a given duration.

Self-collision is on (a swing foot cannot pass through the stance leg), with
every link excluded against its own ancestors (URDF_USE_SELF_COLLISION_EXCLUDE_
ALL_PARENTS): the hip, knee and ankle links of one chain overlap by design,
while the two legs, the feet, the arms and the torso collide with each other.
At the nominal posture no two links touch. :meth:`Simulator.leg_clearance`
measures the distance between the two legs.
"""

import math
from typing import Optional, Tuple

import numpy as np
import pybullet

from zmp_lqr_ros.resources import urdf_path
from zmp_lqr_ros.robot.leg_ik import BodyKinematics
from zmp_lqr_ros.robot.robot_state import cop_from_wrench, FootContact, RobotState  # noqa: F401
from zmp_lqr_ros.robot.model import (
    ACTUATED_JOINTS, FOOT_LINKS, GRAVITY, load_model, nominal_joint_positions, SIDE_PREFIX, SIDES,
    SOLE_LINKS, STANCE_WIDTH, WALK_PELVIS_HEIGHT)
from zmp_lqr_ros.robot.rotations import matrix_to_quat, quat_to_matrix, rot_z


class Simulator:
    """The Atlas-like robot on flat ground in PyBullet, torque controlled."""

    def __init__(self, gui: bool = False, time_step: float = 0.001,
                 urdf: Optional[str] = None, ground_friction: float = 1.0,
                 solver_iterations: int = 10,
                 fall_pelvis_height: float = 0.55, fall_tilt: float = math.radians(40.0),
                 self_collision: bool = True):
        """Start a PyBullet client, load the ground and the robot (torques off)."""
        if time_step <= 0.0 or not math.isfinite(time_step):
            raise ValueError(f'time_step must be positive, got {time_step}')
        self.time_step = float(time_step)
        self.fall_pelvis_height = float(fall_pelvis_height)
        self.fall_tilt = float(fall_tilt)
        self.client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        if self.client < 0:
            raise RuntimeError('cannot connect to PyBullet')
        self._closed = False
        c = self.client
        pybullet.setGravity(0, 0, -GRAVITY, physicsClientId=c)
        pybullet.setTimeStep(self.time_step, physicsClientId=c)
        pybullet.setPhysicsEngineParameter(numSolverIterations=int(solver_iterations),
                                           physicsClientId=c)
        plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=c)
        self.ground = pybullet.createMultiBody(0.0, plane, physicsClientId=c)
        pybullet.changeDynamics(self.ground, -1, lateralFriction=ground_friction,
                                physicsClientId=c)
        self.urdf = str(urdf or urdf_path())
        self.model = load_model(self.urdf) if urdf else load_model()
        self.kinematics = BodyKinematics(self.model)
        flags = pybullet.URDF_USE_INERTIA_FROM_FILE
        if self_collision:
            flags |= (pybullet.URDF_USE_SELF_COLLISION
                      | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS)
        self.robot = pybullet.loadURDF(self.urdf, [0, 0, 1.0], useFixedBase=False, flags=flags,
                                       physicsClientId=c)
        joint_index, link_index = {}, {}
        for i in range(pybullet.getNumJoints(self.robot, physicsClientId=c)):
            info = pybullet.getJointInfo(self.robot, i, physicsClientId=c)
            joint_index[info[1].decode()] = i
            link_index[info[12].decode()] = i
        self.link_index = link_index
        self.joint_ids = [joint_index[name] for name in ACTUATED_JOINTS]
        self.all_links = list(range(len(link_index)))
        self.masses = np.array(
            [pybullet.getDynamicsInfo(self.robot, i, physicsClientId=c)[0]
             for i in [-1] + self.all_links])
        self.total_mass = float(self.masses.sum())
        self._mass_list = self.masses.tolist()
        self.base_inertial_offset = np.array(
            pybullet.getDynamicsInfo(self.robot, -1, physicsClientId=c)[3])
        self.efforts = self.model.efforts()
        self.foot_link_ids = {side: link_index[FOOT_LINKS[side]] for side in SIDES}
        self.leg_link_ids = {side: [link_index[name] for name in self.model.subtree_links(
            f'{SIDE_PREFIX[side]}_uglut') if name in link_index] for side in SIDES}
        self.sole_link_ids = {side: link_index[SOLE_LINKS[side]] for side in SIDES}
        self._sole_link_list = list(self.sole_link_ids.values())
        self._foot_side = {v: k for k, v in self.foot_link_ids.items()}
        # torque control: switch off the default velocity motors
        pybullet.setJointMotorControlArray(
            self.robot, self.joint_ids, pybullet.VELOCITY_CONTROL,
            forces=[0.0] * len(self.joint_ids), physicsClientId=c)
        for i in [-1] + self.all_links:
            pybullet.changeDynamics(self.robot, i, linearDamping=0.0, angularDamping=0.0,
                                    physicsClientId=c)
        self.time = 0.0
        self._torques = np.zeros(len(self.joint_ids))
        self._torque_list = self._torques.tolist()
        self._push_force = np.zeros(3)
        self._push_until = -1.0
        self._push_link = -1
        self._non_foot_contact = False
        self._state: Optional[RobotState] = None

    # ---- set-up ----------------------------------------------------------------
    def reset_standing(self, left=(0.0, 0.5 * STANCE_WIDTH, 0.0),
                       right=(0.0, -0.5 * STANCE_WIDTH, 0.0),
                       pelvis_height: float = WALK_PELVIS_HEIGHT,
                       com_target: Optional[np.ndarray] = None) -> RobotState:
        """
        Place the robot at rest with its soles flat on the ground.

        ``left``/``right`` are (x, y, yaw) of the sole centres; the pelvis is at
        ``pelvis_height`` above the ground with the mean foot yaw, shifted so
        the whole-body COM lies over ``com_target`` (default: the midpoint of
        the soles). Returns the sensed state.
        """
        feet = {'left': left, 'right': right}
        yaw = math.atan2(math.sin(left[2]) + math.sin(right[2]),
                         math.cos(left[2]) + math.cos(right[2]))
        rot_p = rot_z(yaw)
        mid = 0.5 * (np.array(left[:2], float) + np.array(right[:2], float))
        target = mid if com_target is None else np.asarray(com_target, float)[:2]
        q = nominal_joint_positions()
        pelvis = np.array([target[0], target[1], pelvis_height])
        for _ in range(5):
            for side in SIDES:
                x, y, foot_yaw = feet[side]
                leg = self.kinematics.legs[side]
                q_leg, _ = leg.ik(pelvis, rot_p, np.array([x, y, 0.0]), rot_z(foot_yaw))
                if side == 'left':
                    q[4:10] = q_leg
                else:
                    q[10:16] = q_leg
            com = pelvis + rot_p @ self.kinematics.com_in_pelvis(q[4:10], q[10:16])
            pelvis[:2] += target - com[:2]
        c = self.client
        base = pelvis + rot_p @ self.base_inertial_offset
        pybullet.resetBasePositionAndOrientation(self.robot, base.tolist(),
                                                 matrix_to_quat(rot_p), physicsClientId=c)
        pybullet.resetBaseVelocity(self.robot, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        for joint, value in zip(self.joint_ids, q):
            pybullet.resetJointState(self.robot, joint, float(value), 0.0, physicsClientId=c)
        self._push_until = -1.0
        self._non_foot_contact = False
        self._state = None
        return self.state()

    # ---- actuation ---------------------------------------------------------------
    def set_torques(self, torques: np.ndarray) -> np.ndarray:
        """Set the joint torques (ACTUATED_JOINTS order), clipped to the effort limits."""
        tau = np.minimum(np.maximum(np.asarray(torques, dtype=float), -self.efforts),
                         self.efforts)
        # inf is clipped to the limit; a NaN survives the clip and makes the sum NaN
        if tau.shape != self._torques.shape or not math.isfinite(np.add.reduce(tau)):
            raise ValueError(f'torques must be {self._torques.shape[0]} finite values')
        self._torques = tau
        self._torque_list = tau.tolist()    # what every physics step hands PyBullet
        return tau

    def push(self, force, duration: float, link: str = 'pelvis') -> None:
        """Apply a world-frame force (N) at a link's COM from now for ``duration`` s."""
        if duration <= 0.0:
            raise ValueError(f'push duration must be positive, got {duration}')
        if link != 'pelvis' and link not in self.link_index:
            raise ValueError(f'no link {link!r} to push')
        self._push_force = np.asarray(force, dtype=float).reshape(3)
        self._push_until = self.time + duration - 0.5 * self.time_step
        self._push_link = -1 if link == 'pelvis' else self.link_index[link]

    def step(self, steps: int = 1) -> None:
        """Advance the physics by ``steps`` fixed steps with the current torques."""
        c = self.client
        for _ in range(int(steps)):
            pybullet.setJointMotorControlArray(
                self.robot, self.joint_ids, pybullet.TORQUE_CONTROL,
                forces=self._torque_list, physicsClientId=c)
            if self.time < self._push_until:
                if self._push_link == -1:
                    pos = pybullet.getBasePositionAndOrientation(self.robot,
                                                                 physicsClientId=c)[0]
                else:
                    pos = pybullet.getLinkState(self.robot, self._push_link,
                                                physicsClientId=c)[0]
                pybullet.applyExternalForce(self.robot, self._push_link,
                                            self._push_force.tolist(), pos,
                                            pybullet.WORLD_FRAME, physicsClientId=c)
            pybullet.stepSimulation(physicsClientId=c)
            self.time += self.time_step
        self._state = None

    # ---- sensing -----------------------------------------------------------------
    def state(self, with_com: bool = True) -> RobotState:
        """
        Return what the robot senses now; cached until the next physics step.

        ``with_com=False`` may leave the whole-body COM and its velocity None
        (the sensor models do not read them, and they take a velocity
        kinematics pass over every link): asked for later before the next
        step, they are filled in from the same instant.
        """
        cached = self._state
        if cached is not None:
            if with_com and cached.com_position is None:
                cached.com_position, cached.com_velocity = self._com_state()
            return cached
        c, body = self.client, self.robot
        joint_states = pybullet.getJointStates(body, self.joint_ids, physicsClientId=c)
        q = np.array([s[0] for s in joint_states])
        qd = np.array([s[1] for s in joint_states])
        base_pos, base_orn = pybullet.getBasePositionAndOrientation(body, physicsClientId=c)
        base_vel, base_omega = pybullet.getBaseVelocity(body, physicsClientId=c)
        com = com_vel = None
        if with_com:
            com, com_vel = self._com_state(base_pos, base_vel)
        soles = pybullet.getLinkStates(body, self._sole_link_list, computeForwardKinematics=1,
                                       physicsClientId=c)
        rot_p = quat_to_matrix(base_orn)
        pelvis = np.array(base_pos) - rot_p @ self.base_inertial_offset
        sole_pos, sole_rot = {}, {}
        for side, link in zip(self.sole_link_ids, soles):
            sole_pos[side] = np.array(link[4])
            sole_rot[side] = quat_to_matrix(link[5])
        # contact sums in plain floats (this loop runs every tick)
        sums = {index: [0.0] * 7 for index in self._foot_side}   # fx fy fz mx my mz n
        points = pybullet.getContactPoints(bodyA=body, bodyB=self.ground, physicsClientId=c)
        self._note_non_foot_contact(points)
        for point in points:
            acc = sums.get(point[3])
            fn, n = point[9], point[7]
            if acc is None:
                continue
            f1, d1, f2, d2 = point[10], point[11], point[12], point[13]
            fx = fn * n[0] + f1 * d1[0] + f2 * d2[0]
            fy = fn * n[1] + f1 * d1[1] + f2 * d2[1]
            fz = fn * n[2] + f1 * d1[2] + f2 * d2[2]
            px, py, pz = point[6]
            acc[0] += fx
            acc[1] += fy
            acc[2] += fz
            acc[3] += py * fz - pz * fy
            acc[4] += pz * fx - px * fz
            acc[5] += px * fy - py * fx
            acc[6] += 1
        contacts = {}
        for index, side in self._foot_side.items():
            acc = sums[index]
            force = np.array(acc[:3])
            origin = sole_pos[side]
            ox, oy, oz = origin
            torque = np.array([acc[3] - (oy * acc[2] - oz * acc[1]),   # about the sole centre
                               acc[4] - (oz * acc[0] - ox * acc[2]),
                               acc[5] - (ox * acc[1] - oy * acc[0])])
            contacts[side] = FootContact(force, torque, cop_from_wrench(force, torque, origin),
                                         int(acc[6]))
        self._state = RobotState(
            time=self.time, q=q, qd=qd, pelvis_position=pelvis, pelvis_rotation=rot_p,
            pelvis_velocity=np.array(base_vel), pelvis_angular_velocity=np.array(base_omega),
            com_position=com, com_velocity=com_vel, sole_positions=sole_pos,
            sole_rotations=sole_rot, contacts=contacts)
        return self._state

    def _com_state(self, base_pos=None, base_vel=None) -> Tuple[np.ndarray, np.ndarray]:
        """Return the whole-body COM and its velocity: mass-weighted link COM states."""
        c, body = self.client, self.robot
        if base_pos is None:
            base_pos = pybullet.getBasePositionAndOrientation(body, physicsClientId=c)[0]
            base_vel = pybullet.getBaseVelocity(body, physicsClientId=c)[0]
        links = pybullet.getLinkStates(body, self.all_links, computeLinkVelocity=1,
                                       computeForwardKinematics=1, physicsClientId=c)
        masses = self._mass_list    # scalar sums: cheaper than numpy on 22 links
        m = masses[0]
        cx, cy, cz = m * base_pos[0], m * base_pos[1], m * base_pos[2]
        vx, vy, vz = m * base_vel[0], m * base_vel[1], m * base_vel[2]
        for m, link in zip(masses[1:], links):
            p, v = link[0], link[6]
            cx += m * p[0]
            cy += m * p[1]
            cz += m * p[2]
            vx += m * v[0]
            vy += m * v[1]
            vz += m * v[2]
        inv = 1.0 / self.total_mass
        return (np.array([cx * inv, cy * inv, cz * inv]),
                np.array([vx * inv, vy * inv, vz * inv]))

    def leg_clearance(self, max_distance: float = 0.3) -> Tuple[float, str, str]:
        """
        Return the smallest distance between a left-leg and a right-leg link (m).

        With the two link names; (max_distance, '', '') when nothing is that
        close. Negative = penetration (a self-collision being resolved).
        """
        c, body = self.client, self.robot
        best = (float(max_distance), '', '')
        names = {i: n for n, i in self.link_index.items()}
        for left in self.leg_link_ids['left']:
            for right in self.leg_link_ids['right']:
                for point in pybullet.getClosestPoints(body, body, max_distance, left, right,
                                                       physicsClientId=c):
                    if point[8] < best[0]:
                        best = (float(point[8]), names[left], names[right])
        return best

    def _note_non_foot_contact(self, points) -> None:
        """Remember (for good) a ground contact point with load on a link other than the feet."""
        if not self._non_foot_contact:
            feet = self._foot_side
            self._non_foot_contact = any(point[3] not in feet and point[9] > 1e-6
                                         for point in points)

    def fall_reason(self) -> Optional[str]:
        """
        Return why the robot counts as fallen (None while it stands or walks).

        From the sensed state when it is current, else from the three reads
        the test needs (base pose, ground contacts): the same numbers at a
        fraction of the cost of :meth:`state`.
        """
        c, body = self.client, self.robot
        if self._state is not None:
            height, rot_zz = self._state.pelvis_position[2], self._state.pelvis_rotation[2, 2]
        else:
            base_pos, base_orn = pybullet.getBasePositionAndOrientation(body, physicsClientId=c)
            row = quat_to_matrix(base_orn)[2]   # the pelvis origin's height and the tilt
            height = base_pos[2] - float(row @ self.base_inertial_offset)
            rot_zz = row[2]
            self._note_non_foot_contact(pybullet.getContactPoints(
                bodyA=body, bodyB=self.ground, physicsClientId=c))
        if height < self.fall_pelvis_height:
            return f'pelvis height {height:.2f} m below {self.fall_pelvis_height:.2f} m'
        tilt = math.acos(max(-1.0, min(1.0, rot_zz)))
        if tilt > self.fall_tilt:
            return f'trunk tilt {math.degrees(tilt):.0f} deg'
        if self._non_foot_contact:
            return 'a link other than the feet touched the ground'
        return None

    def fallen(self) -> bool:
        """Return True once the robot has fallen; fall_reason says why."""
        return self.fall_reason() is not None

    def close(self) -> None:
        """Disconnect the PyBullet client."""
        if not self._closed:
            pybullet.disconnect(self.client)
            self._closed = True

    def __enter__(self):
        """Use the simulator as a context manager."""
        return self

    def __exit__(self, *exc):
        """Disconnect on leaving the context."""
        self.close()
