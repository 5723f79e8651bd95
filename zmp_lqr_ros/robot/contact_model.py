"""
Contacts for the whole-body QP: friction-cone edges at the sole corners, swing paths, roles.

* :class:`SoleCone`: the linearized friction cone. Each sole corner
  carries four edge directions d_k = (e_z + mu t_k) / |e_z + mu t_k|,
  t_k = +-x, +-y of the world (flat ground, normal +z); the contact wrench
  about the sole centre is W beta, with W = [d_k; r_i x d_k] for the 16
  (corner i, edge k) pairs and beta >= 0. Any beta >= 0 gives forces inside
  the cone (the pyramid is inscribed in it) and a centre of pressure inside
  the sole: neither is clipped afterwards.
* :class:`SwingPath`: the swing foot's lift-travel-land reference with its
  first and second derivatives; after the scheduled touchdown a foot not yet
  on the ground keeps descending at ``descent_speed`` down to ``max_descent``
  below the ground (a late touchdown), then holds there.
* :class:`ContactRoles`: stance or swing per foot from the schedule AND the
  sensed normal force. A foot starts its swing at the scheduled lift-off
  (only if the other foot is in stance); it becomes a stance foot as soon as
  it senses contact after ``early_fraction`` of its swing (an early
  touchdown) or, past the schedule's touchdown, whenever it first senses
  contact (a late one). A swing foot carries no force (the QP bounds its
  beta to zero), so the controller never pushes on a foot in the air.
"""

from dataclasses import dataclass
import math
from typing import Dict, List, Optional, Tuple

import numpy as np

from zmp_lqr_ros.angles import wrap_angle
from zmp_lqr_ros.robot.model import sole_corners, sole_offset, SIDES

EDGES_PER_CORNER = 4
CORNERS_PER_SOLE = 4
BETAS_PER_SOLE = EDGES_PER_CORNER * CORNERS_PER_SOLE


def cone_edges(mu: float) -> np.ndarray:
    """Return the four unit edge directions (4, 3) of the friction pyramid (world)."""
    if not (math.isfinite(mu) and mu > 0.0):
        raise ValueError(f'friction coefficient must be positive, got {mu}')
    edges = np.array([[mu, 0.0, 1.0], [-mu, 0.0, 1.0], [0.0, mu, 1.0], [0.0, -mu, 1.0]])
    return edges / np.linalg.norm(edges, axis=1, keepdims=True)


def sole_contact_points(side: str, margin: float) -> np.ndarray:
    """Return the four sole corners (4, 3) about the sole centre, moved in by ``margin`` (m)."""
    corners = sole_corners(side) - sole_offset(side)
    half = np.abs(corners[:, :2])
    if not (0.0 <= margin < half.min()):
        raise ValueError(f'cop margin must be in [0, {half.min():.3f}) m, got {margin}')
    corners[:, :2] -= margin * np.sign(corners[:, :2])
    return corners


class SoleCone:
    """The friction pyramids at a sole's contact points: their wrench basis W (6, 16)."""

    def __init__(self, points: np.ndarray, edges: np.ndarray):
        """``points`` (4, 3) about the sole centre in the sole frame, ``edges`` (4, 3) world."""
        self.points = np.asarray(points, dtype=float)
        self.forces = np.tile(edges.T, CORNERS_PER_SOLE)       # column 4 i + k = edge k
        # the moments (R p_i) x d_k = -[d_k]x R p_i are linear in R: one (48, 9) map of R's
        # entries (row major), L[c, 4 i + k, a, b] = -[d_k]x[c, a] p_i[b]
        skew = np.zeros((len(edges), 3, 3))
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -edges[:, 2], edges[:, 1], -edges[:, 0]
        skew -= skew.transpose(0, 2, 1)
        self._moment_map = -np.einsum('kca,ib->cikab', skew, self.points).reshape(
            3 * BETAS_PER_SOLE, 9)

    def wrench_basis(self, sole_rotation: np.ndarray, out: np.ndarray) -> np.ndarray:
        """
        Fill ``out`` (6, 16) with the wrench [f; m] about the sole centre of unit edge forces.

        Column 4 i + k is edge k at contact point i; ``sole_rotation`` is the
        sole's world rotation.
        """
        out[:3] = self.forces
        out[3:] = (self._moment_map @ np.ravel(sole_rotation)).reshape(3, BETAS_PER_SOLE)
        return out


def minimum_jerk3(s: float) -> Tuple[float, float, float]:
    """Return h(s) = 10 s^3 - 15 s^4 + 6 s^5 and its first two derivatives, s in [0, 1]."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    return (s ** 3 * (10.0 + s * (-15.0 + 6.0 * s)), 30.0 * s * s * (1.0 - s) ** 2,
            60.0 * s * (1.0 - s) * (1.0 - 2.0 * s))


@dataclass
class SwingReference:
    """The swing sole's reference at one instant (world frame, sole centre)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: float
    yaw_rate: float
    yaw_acceleration: float


class SwingPath:
    """
    Lift, travel and land: the swing sole from its lift-off pose to the foothold.

    x, y and yaw move by minimum jerk in the middle 80 % of the swing; z is
    a bump 64 H s^3 (1 - s)^3 of height H over the whole swing (plus the
    lift-off height blended away). Past the scheduled touchdown the
    reference descends at ``descent_speed`` to ``max_descent`` below ground.
    """

    def __init__(self, start: np.ndarray, start_yaw: float, target: Tuple[float, float, float],
                 t_start: float, t_end: float, step_height: float,
                 descent_speed: float, max_descent: float):
        """Start at ``start`` (3,) / ``start_yaw``, land on ``target`` (x, y, yaw)."""
        self.start = np.array(start, dtype=float)
        self.start_yaw = float(start_yaw)
        self.delta = np.array([target[0] - start[0], target[1] - start[1]])
        self.delta_yaw = wrap_angle(target[2] - start_yaw)
        self.t_start = float(t_start)
        self.duration = max(float(t_end) - float(t_start), 1e-3)
        self.step_height = float(step_height)
        self.descent_speed = float(descent_speed)
        self.max_descent = float(max_descent)

    def __call__(self, t: float) -> SwingReference:
        """Return the reference at time t."""
        T = self.duration
        s = (t - self.t_start) / T
        h, dh, ddh = minimum_jerk3((s - 0.1) / 0.8)
        travel = 0.8 * T
        position = np.empty(3)
        velocity = np.zeros(3)
        acceleration = np.zeros(3)
        position[:2] = self.start[:2] + h * self.delta
        velocity[:2] = dh / travel * self.delta
        acceleration[:2] = ddh / travel ** 2 * self.delta
        if s < 1.0:
            sc = max(s, 0.0)
            H = self.step_height
            hz, dhz, ddhz = minimum_jerk3(sc)
            z0 = self.start[2]
            position[2] = 64.0 * H * sc ** 3 * (1.0 - sc) ** 3 + z0 * (1.0 - hz)
            velocity[2] = (192.0 * H * sc ** 2 * (1.0 - sc) ** 2 * (1.0 - 2.0 * sc)
                           - z0 * dhz) / T
            curvature = (1.0 - 2.0 * sc) ** 2 - sc * (1.0 - sc)
            acceleration[2] = (384.0 * H * sc * (1.0 - sc) * curvature - z0 * ddhz) / T ** 2
        else:   # late: keep descending until contact, to a limit
            depth = self.descent_speed * (t - self.t_start - T)
            if depth < self.max_descent:
                position[2] = -depth
                velocity[2] = -self.descent_speed
            else:
                position[2] = -self.max_descent
        return SwingReference(position, velocity, acceleration,
                              self.start_yaw + h * self.delta_yaw,
                              dh / travel * self.delta_yaw, ddh / travel ** 2 * self.delta_yaw)


@dataclass
class Touchdown:
    """A landed step: planned foothold vs the sole pose sensed at touchdown."""

    step_index: int
    side: str
    time: float
    planned: np.ndarray    # (x, y, yaw)
    sensed: np.ndarray     # (x, y, yaw)

    @property
    def position_error(self) -> float:
        """Return the horizontal distance planned -> sensed (m)."""
        return float(np.hypot(*(self.sensed[:2] - self.planned[:2])))


def swing_key(phase) -> Optional[Tuple[str, float, float]]:
    """Return what identifies a swing across replans (side and foothold, to the mm)."""
    if phase.swing_side is None or phase.swing_target is None:
        return None
    target = phase.swing_target
    return (phase.swing_side, round(float(target.x), 3), round(float(target.y), 3))


class ContactRoles:
    """Stance or swing per foot, from the contact schedule and the sensed normal forces."""

    def __init__(self, contact_force: float, early_fraction: float, release_force: float,
                 bounce_window: float):
        """
        Contact is sensed above ``contact_force`` (N) of normal force.

        A foot that bounces (below ``release_force`` within ``bounce_window``
        s of its touchdown) is in the air again: it lands anew.
        """
        self.contact_force = float(contact_force)
        self.early_fraction = float(early_fraction)
        self.release_force = float(release_force)
        self.bounce_window = float(bounce_window)
        self.reset()

    def reset(self) -> None:
        """Both feet in stance, no swing."""
        self.stance = {side: True for side in SIDES}
        self.swings: Dict[str, tuple] = {}            # side -> (key, phase) of its last swing
        self.touchdown_time = {side: -math.inf for side in SIDES}
        self.events: List[Tuple[str, str]] = []       # (side, 'liftoff' | 'touchdown' | 'bounce')

    def update(self, t: float, phase, normal_forces: Dict[str, float]) -> Dict[str, bool]:
        """Advance to time t with the schedule's phase; return stance per foot."""
        self.events = []
        key = swing_key(phase)
        progress = (t - phase.start) / max(phase.end - phase.start, 1e-6)
        for side in SIDES:
            other = SIDES[1 - SIDES.index(side)]
            last = self.swings.get(side)
            force = normal_forces[side]
            if self.stance[side]:
                # lift off at the scheduled swing (once per swing), other foot in stance
                if (phase.swing_side == side and (last is None or last[0] != key)
                        and self.stance[other] and progress < self.early_fraction):
                    self.stance[side] = False
                    self.swings[side] = (key, phase)
                    self.events.append((side, 'liftoff'))
                elif (force < self.release_force
                      and t - self.touchdown_time[side] < self.bounce_window):
                    self.stance[side] = False
                    self.touchdown_time[side] = -math.inf
                    self.events.append((side, 'bounce'))
            elif force > self.contact_force:
                swing = last[1] if last is not None else None
                done = (1.0 if swing is None
                        else (t - swing.start) / max(swing.end - swing.start, 1e-6))
                if last is None or key != last[0] or done >= self.early_fraction:
                    self.stance[side] = True
                    self.touchdown_time[side] = t
                    self.events.append((side, 'touchdown'))
        return self.stance
