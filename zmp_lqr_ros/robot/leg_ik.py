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

from zmp_lqr_ros.angles import wrap_angle
from zmp_lqr_ros.robot.model import (
    check_side, leg_joint_names, load_model, RobotModel, SIDE_PREFIX, sole_offset, SIDES)
from zmp_lqr_ros.robot.tuple_math import (
    rotate, rotation_product, ROTATION_IDENTITY, vector_sum)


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
        check_side(side)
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
        self._sole = tuple(self.sole.tolist())
        self._hip = tuple(self.hip.tolist())
        self._pitch_offset = tuple(self.pitch_offset.tolist())
        self._thigh_xz = (float(self.thigh[0]), float(self.thigh[2]))
        self._shin_z = float(self.shin[2])
        self._thigh = tuple(self.thigh.tolist())
        self._shin = tuple(self.shin.tolist())
        self.lower = np.array([j.lower for j in joints])
        self.upper = np.array([j.upper for j in joints])
        self.effort = np.array([j.effort for j in joints])
        prefix = SIDE_PREFIX[side]
        link_names = [f'{prefix}_{n}'
                      for n in ('uglut', 'lglut', 'uleg', 'lleg', 'talus', 'foot')]
        self.link_masses = np.array([model.links[n].mass for n in link_names])
        self.link_com_local = np.array([model.links[n].com for n in link_names])
        self.mass = float(self.link_masses.sum())
        self._coms = [tuple(c) for c in self.link_com_local.tolist()]
        self._masses = tuple(self.link_masses.tolist())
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
        of reach and the leg was stretched toward it instead. Scalar code:
        this runs twice per control tick.
        """
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(
            sole_rotation, dtype=float).tolist()
        px, py, pz = np.asarray(sole_position, dtype=float).tolist()
        sx, sy, sz = self._sole
        hx, hy, hz = self._hip
        # ankle A relative to the hip point H
        rx = px - (r00 * sx + r01 * sy + r02 * sz) - hx
        ry = py - (r10 * sx + r11 * sy + r12 * sz) - hy
        rz = pz - (r20 * sx + r21 * sy + r22 * sz) - hz
        # hip pitch axis e: e . x_f = 0 and e . r = o_y, closest to the pelvis y axis
        fx, fy, fz = r00, r10, r20
        ux, uy, uz = -fy * fx, 1.0 - fy * fy, -fy * fz
        u_norm = math.sqrt(ux * ux + uy * uy + uz * uz)
        if u_norm < 1e-9:
            raise ValueError('foot x axis parallel to the pelvis y axis: no leg solution')
        ux, uy, uz = ux / u_norm, uy / u_norm, uz / u_norm
        wx, wy, wz = fy * uz - fz * uy, fz * ux - fx * uz, fx * uy - fy * ux
        ru = rx * ux + ry * uy + rz * uz
        rw = rx * wx + ry * wy + rz * wz
        rho = math.hypot(ru, rw)
        ox, oy, oz = self._pitch_offset
        if rho <= abs(oy):
            raise ValueError('ankle too close to the hip axis: no leg solution')
        psi = math.atan2(rw, ru)
        gamma = math.acos(oy / rho)
        phi = min((wrap_angle(psi + gamma), wrap_angle(psi - gamma)), key=abs)
        cp, sp = math.cos(phi), math.sin(phi)
        ex, ey, ez = cp * ux + sp * wx, cp * uy + sp * wy, cp * uz + sp * wz
        hpx = math.asin(max(-1.0, min(1.0, ez)))
        hpz = math.atan2(-ex, ey)
        ca, sa, cb, sb = math.cos(hpz), math.sin(hpz), math.cos(hpx), math.sin(hpx)
        # G = Rz(hpz) Rx(hpx); d = G^T r - o (hip pitch joint -> ankle, y = 0)
        g00, g01, g02 = ca, -sa * cb, sa * sb
        g10, g11, g12 = sa, ca * cb, -ca * sb
        g20, g21, g22 = 0.0, sb, cb
        dx = g00 * rx + g10 * ry + g20 * rz - ox
        dz = g02 * rx + g12 * ry + g22 * rz - oz
        cos_k = (dx * dx + dz * dz - self._len_sq) / (2.0 * self._rho)
        exact = True
        if cos_k > 1.0 or cos_k < -1.0:
            exact = False
            cos_k = max(-1.0, min(1.0, cos_k))
        kny = self._delta + math.acos(cos_k)
        tx, tz, shz = self._thigh_xz[0], self._thigh_xz[1], self._shin_z
        vx = tx + shz * math.sin(kny)
        vz = tz + shz * math.cos(kny)
        hpy = wrap_angle(math.atan2(dx, dz) - math.atan2(vx, vz))
        # M = G^T R_f = Ry(c) Rx(akx)
        m00 = g00 * r00 + g10 * r10 + g20 * r20
        m20 = g02 * r00 + g12 * r10 + g22 * r20
        m01 = g00 * r01 + g10 * r11 + g20 * r21
        m11 = g01 * r01 + g11 * r11 + g21 * r21
        m21 = g02 * r01 + g12 * r11 + g22 * r21
        c = math.atan2(-m20, m00)
        akx = math.atan2(math.sin(c) * m01 + math.cos(c) * m21, m11)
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
    def frame_tuples(self, q, p0=(0.0, 0.0, 0.0), r0=ROTATION_IDENTITY):
        """
        Return the leg kinematics as plain tuples (the per-tick fast path).

        q: 6 floats; p0: pelvis position 3-tuple; r0: pelvis rotation as a
        row-major 9-tuple. Returns (joint positions, joint axes, link COMs)
        as lists of 3-tuples (hpz..akx / uglut..foot), the sole position
        3-tuple and the sole rotation 9-tuple.
        """
        hpz, hpx, hpy, kny, aky, akx = q
        ca, sa, cb, sb = math.cos(hpz), math.sin(hpz), math.cos(hpx), math.sin(hpx)
        r1 = rotation_product(r0, (ca, -sa, 0.0, sa, ca, 0.0, 0.0, 0.0, 1.0))
        r2 = rotation_product(r1, (1.0, 0.0, 0.0, 0.0, cb, -sb, 0.0, sb, cb))
        # the three pitch joints share the lglut y axis: R3..R5 = R2 Ry(cumulative pitch)
        rots = [r1, r2]
        for angle in (hpy, hpy + kny, hpy + kny + aky):
            c, s = math.cos(angle), math.sin(angle)
            rots.append(rotation_product(r2, (c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)))
        c, s = math.cos(akx), math.sin(akx)
        r6 = rotation_product(rots[4], (1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c))
        rots.append(r6)
        p1 = vector_sum(p0, rotate(r0, self._hip))
        p3 = vector_sum(p1, rotate(r2, self._pitch_offset))
        p4 = vector_sum(p3, rotate(rots[2], self._thigh))
        p5 = vector_sum(p4, rotate(rots[3], self._shin))
        positions = [p1, p1, p3, p4, p5, p5]
        coms = [vector_sum(p, rotate(r, c)) for p, r, c in zip(positions, rots, self._coms)]
        pitch_axis = (r2[1], r2[4], r2[7])
        axes = [(r1[2], r1[5], r1[8]), (r2[0], r2[3], r2[6]), pitch_axis, pitch_axis,
                pitch_axis, (r6[0], r6[3], r6[6])]
        return positions, axes, coms, vector_sum(p5, rotate(r6, self._sole)), r6

    def frames(self, q, pelvis_position=None, pelvis_rotation=None) -> LegFrames:
        """Return the world joint origins, axes, link COMs and sole pose at q."""
        p0 = (0.0, 0.0, 0.0) if pelvis_position is None else tuple(
            np.asarray(pelvis_position, float).tolist())
        r0 = ROTATION_IDENTITY if pelvis_rotation is None else tuple(
            np.asarray(pelvis_rotation, float).ravel().tolist())
        positions, axes, coms, sole, r6 = self.frame_tuples(
            np.asarray(q, dtype=float).tolist(), p0, r0)
        return LegFrames(np.array(positions), np.array(axes), np.array(coms),
                         self.link_masses, np.array(sole), np.array(r6).reshape(3, 3))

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
