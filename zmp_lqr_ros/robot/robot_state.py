"""
The robot's state as the simulator senses it, and as the state estimator estimates it.

Pure (numpy only), so that the estimator and the controller share the
dataclass without importing PyBullet; ``robot.simulator`` re-exports it.
"""

from dataclasses import dataclass, field
from typing import Dict, Optional, Tuple

import numpy as np

from zmp_lqr_ros.robot.rotations import matrix_to_quat


@dataclass
class FootContact:
    """Sum of the ground contact forces on one foot, in the world frame."""

    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torque: np.ndarray = field(default_factory=lambda: np.zeros(3))  # about the sole centre
    cop: Optional[np.ndarray] = None     # centre of pressure on the ground, None if no load
    points: int = 0

    @property
    def normal_force(self) -> float:
        """Return the vertical (ground-normal) force component (N)."""
        return float(self.force[2])


@dataclass
class RobotState:
    """Everything the simulator senses at one instant (world frame, SI units)."""

    time: float
    q: np.ndarray                   # (16,) ACTUATED_JOINTS order
    qd: np.ndarray                  # (16,)
    pelvis_position: np.ndarray     # (3,) URDF pelvis frame origin
    pelvis_rotation: np.ndarray     # (3, 3)
    pelvis_velocity: np.ndarray     # (3,) linear velocity of the pelvis COM
    pelvis_angular_velocity: np.ndarray
    com_position: np.ndarray        # (3,) whole-body COM (None: Simulator.state(with_com=False))
    com_velocity: np.ndarray        # (3,)
    sole_positions: Dict[str, np.ndarray]
    sole_rotations: Dict[str, np.ndarray]
    contacts: Dict[str, FootContact]

    @property
    def pelvis_quaternion(self) -> Tuple[float, float, float, float]:
        """Return the pelvis orientation as (x, y, z, w)."""
        return matrix_to_quat(self.pelvis_rotation)

    def zmp(self, min_force: float = 20.0) -> Optional[np.ndarray]:
        """Return the whole-robot centre of pressure (2,) from both feet, None if airborne."""
        total, moment = 0.0, np.zeros(2)
        for contact in self.contacts.values():
            if contact.cop is not None and contact.normal_force > 0.0:
                total += contact.normal_force
                moment += contact.normal_force * contact.cop[:2]
        if total < min_force:
            return None
        return moment / total


def cop_from_wrench(force: np.ndarray, torque: np.ndarray, origin: np.ndarray,
                    ground_z: float = 0.0) -> Optional[np.ndarray]:
    """
    Return the centre of pressure on the plane z = ground_z of a wrench.

    The wrench (force, torque about ``origin``) acts on the foot; the COP is
    the point of that plane about which the horizontal moment vanishes.
    """
    fx, fy, fz = map(float, force)      # plain floats: this runs four times a tick
    if fz <= 1e-6:
        return None
    ox, oy, oz = map(float, origin)
    dz = ground_z - oz
    return np.array([ox + (-float(torque[1]) + dz * fx) / fz,
                     oy + (float(torque[0]) + dz * fy) / fz, ground_z])
