"""
Analytic inverse and forward kinematics of the Atlas-like 6-DOF leg.

Chain (left leg; the right mirrors y): pelvis -hpz(z)-> uglut -hpx(x)->
lglut -hpy(y)-> uleg -kny(y)-> lleg -aky(y)-> talus -akx(x)-> foot, with the
hip yaw/roll axes intersecting at the hip point H, the hip pitch axis offset
from H by ``o`` (in lglut), the knee and ankle offsets in the sagittal plane
(zero y) and the two ankle axes intersecting at the ankle point A.

Closed-form inverse: the foot orientation is Rz(hpz) Rx(hpx) Ry(c) Rx(akx),
c = hpy + kny + aky. The hip pitch axis e = Rz(hpz) Rx(hpx) e_y is therefore
orthogonal to the foot x axis (akx axis) and, because the thigh and shin have
no y offset, satisfies (A - H) . e = o_y. These two conditions put e on a
circle where a single trigonometric equation picks it; hpz and hpx follow
from e, the knee from the hip-pitch-to-ankle distance, hpy from the angle of
that vector and the ankle pair from the remaining rotation.
"""

import math
from typing import NamedTuple, Optional, Tuple

import numpy as np

from zmp_lqr_ros.robot.model import (
    leg_joint_names, load_model, RobotModel, SIDE_PREFIX, sole_offset, SIDES)


def rot_x(angle: float) -> np.ndarray:
    """Return the rotation matrix about x."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """Return the rotation matrix about y."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    """Return the rotation matrix about z."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Return Rz(yaw) Ry(pitch) Rx(roll) (URDF / PyBullet convention)."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def quat_to_matrix(quat) -> np.ndarray:
    """Return the rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = quat
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def matrix_to_quat(rot: np.ndarray) -> Tuple[float, float, float, float]:
    """Return the unit quaternion (x, y, z, w) of a rotation matrix."""
    trace = rot[0, 0] + rot[1, 1] + rot[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        return ((rot[2, 1] - rot[1, 2]) / s, (rot[0, 2] - rot[2, 0]) / s,
                (rot[1, 0] - rot[0, 1]) / s, 0.25 * s)
    i = int(np.argmax(np.diag(rot)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(max(1.0 + rot[i, i] - rot[j, j] - rot[k, k], 1e-300))
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (rot[j, i] + rot[i, j]) / s
    q[k] = (rot[k, i] + rot[i, k]) / s
    q[3] = (rot[k, j] - rot[j, k]) / s
    return tuple(q)


def yaw_of(rot: np.ndarray) -> float:
    """Return the yaw (rad) of a rotation matrix (heading of its x axis)."""
    return math.atan2(rot[1, 0], rot[0, 0])


def wrap_angle(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class LegFrames(NamedTuple):
    """World-frame leg kinematics at one configuration."""

    joint_positions: np.ndarray   # (6, 3) joint origins, hpz..akx
    joint_axes: np.ndarray        # (6, 3) unit joint axes
    link_coms: np.ndarray         # (6, 3) COMs of uglut, lglut, uleg, lleg, talus, foot
    link_masses: np.ndarray       # (6,)
    sole_position: np.ndarray     # (3,)
    sole_rotation: np.ndarray     # (3, 3)


class LegKinematics:
    """Analytic IK/FK of one leg, with the geometry read from the URDF."""

    def __init__(self, side: str, model: Optional[RobotModel] = None):
        """Read the leg's joint offsets, limits and link inertials from the model."""
        if side not in SIDES:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        model = model or load_model()
        self.side = side
        self.names = leg_joint_names(side)
        joints = [model.joint(name) for name in self.names]
        self.hip = np.array(joints[0].origin)            # H in the pelvis frame
        if np.any(np.array(joints[1].origin)) or np.any(np.array(joints[5].origin)):
            raise ValueError('hpx must sit on hpz and akx on aky for the analytic IK')
        self.pitch_offset = np.array(joints[2].origin)   # o, in lglut
        self.thigh = np.array(joints[3].origin)          # hpy -> knee, in uleg
        self.shin = np.array(joints[4].origin)           # knee -> ankle, in lleg
        if abs(self.thigh[1]) > 0.0 or abs(self.shin[1]) > 0.0:
            raise ValueError('thigh and shin must have no lateral offset for the analytic IK')
        self.sole = sole_offset(side)
        self.lower = np.array([j.lower for j in joints])
        self.upper = np.array([j.upper for j in joints])
        self.effort = np.array([j.effort for j in joints])
        prefix = SIDE_PREFIX[side]
        link_names = [f'{prefix}_{n}'
                      for n in ('uglut', 'lglut', 'uleg', 'lleg', 'talus', 'foot')]
        self.link_masses = np.array([model.links[n].mass for n in link_names])
        self.link_com_local = np.array([model.links[n].com for n in link_names])
        self.mass = float(self.link_masses.sum())
        # knee geometry: |thigh + Ry(kny) shin|^2 = a + 2 rho cos(kny - delta)
        lx, lz = self.thigh[0], self.thigh[2]
        sz = self.shin[2]
        self._len_sq = lx * lx + lz * lz + sz * sz
        self._rho = math.hypot(lx * sz, lz * sz)
        self._delta = math.atan2(lx * sz, lz * sz)

    # ---- inverse kinematics ------------------------------------------------
    def ik_local(self, sole_position: np.ndarray, sole_rotation: np.ndarray
                 ) -> Tuple[np.ndarray, bool]:
        """
        Solve the leg joints for a sole pose given in the pelvis frame.

        Returns (q, exact): q = (hpz, hpx, hpy, kny, aky, akx) in rad (not
        clipped to the joint limits) and exact = False when the sole was out
        of reach and the leg was stretched toward it instead.
        """
        rot_f = np.asarray(sole_rotation, dtype=float)
        ankle = np.asarray(sole_position, dtype=float) - rot_f @ self.sole
        r = ankle - self.hip
        x_f = rot_f[:, 0]
        # hip pitch axis e: e . x_f = 0 and e . r = o_y, closest to the pelvis y axis
        u = np.array([0.0, 1.0, 0.0]) - x_f[1] * x_f
        u_norm = math.sqrt(u @ u)
        if u_norm < 1e-9:
            raise ValueError('foot x axis parallel to the pelvis y axis: no leg solution')
        u /= u_norm
        w = np.cross(x_f, u)
        ru, rw = float(r @ u), float(r @ w)
        rho = math.hypot(ru, rw)
        o_y = self.pitch_offset[1]
        exact = True
        if rho <= abs(o_y):
            raise ValueError('ankle too close to the hip axis: no leg solution')
        psi = math.atan2(rw, ru)
        gamma = math.acos(o_y / rho)
        phi = min((wrap_angle(psi + gamma), wrap_angle(psi - gamma)), key=abs)
        e = math.cos(phi) * u + math.sin(phi) * w
        hpx = math.asin(max(-1.0, min(1.0, e[2])))
        hpz = math.atan2(-e[0], e[1])
        rot_g = rot_z(hpz) @ rot_x(hpx)
        d = rot_g.T @ r - self.pitch_offset           # hip pitch joint -> ankle, y = 0
        cos_k = (d[0] * d[0] + d[2] * d[2] - self._len_sq) / (2.0 * self._rho)
        if cos_k > 1.0 or cos_k < -1.0:
            exact = False
            cos_k = max(-1.0, min(1.0, cos_k))
        kny = self._delta + math.acos(cos_k)
        ck, sk = math.cos(kny), math.sin(kny)
        vx = self.thigh[0] + self.shin[2] * sk
        vz = self.thigh[2] + self.shin[2] * ck
        hpy = math.atan2(d[0], d[2]) - math.atan2(vx, vz)
        hpy = wrap_angle(hpy)
        m = rot_g.T @ rot_f                            # = Ry(c) Rx(akx)
        c = math.atan2(-m[2, 0], m[0, 0])
        n = rot_y(c).T @ m
        akx = math.atan2(n[2, 1], n[1, 1])
        aky = wrap_angle(c - hpy - kny)
        return np.array([hpz, hpx, hpy, kny, aky, akx]), exact

    def ik(self, pelvis_position, pelvis_rotation, sole_position, sole_rotation
           ) -> Tuple[np.ndarray, bool]:
        """Solve the leg joints for a world sole pose and a world pelvis pose."""
        rot_p = np.asarray(pelvis_rotation, dtype=float)
        rel_pos = rot_p.T @ (np.asarray(sole_position, dtype=float) - pelvis_position)
        rel_rot = rot_p.T @ np.asarray(sole_rotation, dtype=float)
        return self.ik_local(rel_pos, rel_rot)

    # ---- forward kinematics ------------------------------------------------
    def frames(self, q, pelvis_position=None, pelvis_rotation=None) -> LegFrames:
        """Return the world joint origins, axes, link COMs and sole pose at q."""
        p0 = np.zeros(3) if pelvis_position is None else np.asarray(pelvis_position, float)
        r0 = np.eye(3) if pelvis_rotation is None else np.asarray(pelvis_rotation, float)
        hpz, hpx, hpy, kny, aky, akx = (float(v) for v in q)
        r1 = r0 @ rot_z(hpz)
        r2 = r1 @ rot_x(hpx)
        r3 = r2 @ rot_y(hpy)
        r4 = r3 @ rot_y(kny)
        r5 = r4 @ rot_y(aky)
        r6 = r5 @ rot_x(akx)
        p1 = p0 + r0 @ self.hip
        p3 = p1 + r2 @ self.pitch_offset
        p4 = p3 + r3 @ self.thigh
        p5 = p4 + r4 @ self.shin
        positions = np.array([p1, p1, p3, p4, p5, p5])
        axes = np.array([r1[:, 2], r2[:, 0], r3[:, 1], r4[:, 1], r5[:, 1], r6[:, 0]])
        rots = (r1, r2, r3, r4, r5, r6)
        coms = np.array([p + r @ c for p, r, c in zip(positions, rots, self.link_com_local)])
        return LegFrames(positions, axes, coms, self.link_masses,
                         p5 + r6 @ self.sole, r6)

    def fk(self, q, pelvis_position=None, pelvis_rotation=None
           ) -> Tuple[np.ndarray, np.ndarray]:
        """Return the sole centre position (3,) and rotation (3, 3) at q."""
        frames = self.frames(q, pelvis_position, pelvis_rotation)
        return frames.sole_position, frames.sole_rotation


class BodyKinematics:
    """Both legs plus the rigid upper body: whole-body COM in the pelvis frame."""

    def __init__(self, model: Optional[RobotModel] = None):
        """Build both legs and the COM of the links above the hips (trunk at zero)."""
        model = model or load_model()
        self.model = model
        self.legs = {side: LegKinematics(side, model) for side in SIDES}
        leg_links = set()
        for side in SIDES:
            leg_links.update(model.subtree_links(f'{SIDE_PREFIX[side]}_uglut'))
        mass, moment = 0.0, np.zeros(3)
        for name, link in model.links.items():
            if name in leg_links:
                continue
            mass += link.mass
            moment += link.mass * (model.link_origin_zero(name) + np.array(link.com))
        # the fixed sole frames below the feet are part of the legs
        self.upper_mass = mass
        self.upper_com = moment / mass
        self.total_mass = model.total_mass

    def com_in_pelvis(self, q_left, q_right) -> np.ndarray:
        """Return the whole-body COM in the pelvis frame (trunk joints at zero)."""
        moment = self.upper_mass * self.upper_com
        mass = self.upper_mass
        for side, q in (('left', q_left), ('right', q_right)):
            frames = self.legs[side].frames(q)
            moment = moment + frames.link_masses @ frames.link_coms
            mass += frames.link_masses.sum()
        return moment / mass
