"""
The ground reaction the J^T walking controller asks of its stance feet.

Step 2 and the wrench of step 3 in robot.walking_controller: the centre of
pressure that gives the COM its LQR acceleration, limited to the soles in
support and split between them in double support (:func:`distribute_cop`),
and the total ground force through the COM from that COP, whose vertical part
holds the pelvis height, with the moment that keeps the pelvis upright at the
feet's mean yaw (:func:`stance_wrench`).
"""

import math
from typing import Dict, Tuple

import numpy as np

from zmp_lqr_ros.robot.model import GRAVITY, SIDES, SOLE_X_RANGE, SOLE_Y_RANGE_LEFT


def sole_half_extents(cop_margin: float) -> Tuple[float, float]:
    """Return the half length and half width (m) of the sole rectangle shrunk by the margin."""
    x_lo, x_hi = SOLE_X_RANGE
    y_lo, y_hi = SOLE_Y_RANGE_LEFT
    # sole rectangle around the sole centre, shrunk by the margin
    return (max(0.5 * (x_hi - x_lo) - cop_margin, 0.0),
            max(0.5 * (y_hi - y_lo) - cop_margin, 0.0))


def clip_to_sole(hold: np.ndarray, point, half_length: float, half_width: float
                 ) -> np.ndarray:
    """Return a ground point clipped into the sole rectangle of a foot held at ``hold``."""
    x, y, _, yaw = hold
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = point[0] - x, point[1] - y
    lx = min(max(c * dx + s * dy, -half_length), half_length)
    ly = min(max(-s * dx + c * dy, -half_width), half_width)
    return np.array([x + c * lx - s * ly, y + s * lx + c * ly, 0.0])


def distribute_cop(zmp_des: np.ndarray, support: Tuple[str, ...],
                   holds: Dict[str, np.ndarray], half_length: float, half_width: float):
    """
    Split the desired COP over the support soles; return points, shares, COP.

    ``holds`` are the held (x, y, z, yaw) of the feet. In double support the
    share alpha of the left foot is where the COP lies between the two feet.
    """
    if len(support) == 1:
        side = support[0]
        point = clip_to_sole(holds[side], zmp_des, half_length, half_width)
        return {side: point}, {side: 1.0}, point[:2]
    pl, pr = holds['left'][:2], holds['right'][:2]
    d = pl - pr
    alpha = float(np.clip((zmp_des - pr) @ d / max(d @ d, 1e-9), 0.0, 1.0))
    centre = alpha * pl + (1.0 - alpha) * pr
    offset = zmp_des - centre
    points = {side: clip_to_sole(holds[side], holds[side][:2] + offset, half_length, half_width)
              for side in SIDES}
    zmp = alpha * points['left'][:2] + (1.0 - alpha) * points['right'][:2]
    return points, {'left': alpha, 'right': 1.0 - alpha}, zmp


def stance_wrench(state, zmp: np.ndarray, yaw: float, gains, mass: float,
                  pelvis_height: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the total ground force (3,) and trunk moment (3,) to apply.

    ``gains`` are the controller's ControllerGains (height, tilt and yaw
    gains), ``mass`` the robot's total mass (kg) and ``pelvis_height`` the
    commanded pelvis height (m).
    """
    g = gains
    height = float(state.pelvis_position[2])
    fz = mass * (GRAVITY + g.height_kp * (pelvis_height - height)
                 - g.height_kd * float(state.pelvis_velocity[2]))
    fz = max(fz, 0.0)
    cx, cy, cz = state.com_position.tolist()
    lever = max(cz, 0.3)
    force = np.array([fz * (cx - zmp[0]) / lever, fz * (cy - zmp[1]) / lever, fz])
    # orientation error E = Rz(yaw)^T R of the pelvis against upright with the
    # commanded yaw; its small-angle rotation vector, rotated back to the world
    (r00, r01, r02), (r10, r11, r12), (r20, r21, _) = state.pelvis_rotation.tolist()
    c, s = math.cos(yaw), math.sin(yaw)
    e21, e12 = r21, -s * r02 + c * r12
    e02, e20 = c * r02 + s * r12, r20
    e10, e01 = -s * r00 + c * r10, c * r01 + s * r11
    v0, v1, v2 = 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)
    wx, wy, wz = c * v0 - s * v1, s * v0 + c * v1, v2
    ox, oy, oz = state.pelvis_angular_velocity.tolist()
    moment = np.array([-g.tilt_kp * wx - g.tilt_kd * ox, -g.tilt_kp * wy - g.tilt_kd * oy,
                       -g.yaw_kp * wz - g.yaw_kd * oz])
    return force, moment
