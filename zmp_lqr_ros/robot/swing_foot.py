"""
The swing foot's task-space reference in the J^T walking controller.

Step 4 of robot.walking_controller: the foot lifts, travels (minimum jerk,
with yaw) and touches down on the planned foothold at the scheduled
touchdown time. Its x, y follow a second-order tracker (:class:`SwingTracker`,
gains Kp, Kd) of that reference, on the foot position relative to the
measured pelvis like a leg servo; z and yaw follow the reference itself.
"""

import numpy as np

from zmp_lqr_ros.angles import wrap_angle


def minimum_jerk(s: float):
    """Return h(s) = 10 s^3 - 15 s^4 + 6 s^5 and dh/ds, s clipped to [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s)), 30.0 * s * s * (1.0 - s) ** 2


class SwingTracker:
    """Second-order task-space tracker of the swing-foot x, y reference."""

    def __init__(self, position, kp: float, kd: float):
        """Start at rest at ``position`` (2,) with gains kp (1/s^2), kd (1/s)."""
        self.position = np.array(position, dtype=float)
        self.velocity = np.zeros(2)
        self.kp = float(kp)
        self.kd = float(kd)

    def update(self, reference, reference_velocity, dt: float) -> np.ndarray:
        """Advance dt toward the reference (semi-implicit Euler); return the position."""
        acc = (self.kp * (np.asarray(reference) - self.position)
               + self.kd * (np.asarray(reference_velocity) - self.velocity))
        self.velocity = self.velocity + dt * acc
        self.position = self.position + dt * self.velocity
        return self.position


def start_swing_tracker(hold: np.ndarray, state, kp: float, kd: float) -> SwingTracker:
    """Start a swing tracker at the held foot (x, y, z, yaw), at rest in the world."""
    tracker = SwingTracker(hold[:2] - state.pelvis_position[:2], kp, kd)
    tracker.velocity = -np.array(state.pelvis_velocity[:2], dtype=float)
    return tracker


def swing_sole_target(start: np.ndarray, phase, t: float, state, tracker: SwingTracker,
                      dt: float, step_height: float) -> np.ndarray:
    """
    Return the commanded swing sole (x, y, z, yaw) at time t.

    ``start`` is the foot's held (x, y, z, yaw) at lift-off, ``phase`` the
    schedule's swing phase. The x, y tracker works on the foot position
    relative to the measured pelvis (like a leg servo): with weak gains the
    foot lags its reference and is dragged along by the pelvis sway.
    """
    goal = phase.swing_target
    duration = max(phase.end - phase.start, 1e-6)
    s = (t - phase.start) / duration
    # x, y, yaw travel in the middle 80 % of the swing; z lifts and lands
    s_xy = (s - 0.1) / 0.8
    h, dh = minimum_jerk(s_xy)
    dh = dh / (0.8 * duration) if 0.0 < s_xy < 1.0 else 0.0
    delta = np.array([goal.x - start[0], goal.y - start[1]])
    pelvis = state.pelvis_position[:2]
    ref = start[:2] + h * delta - pelvis
    ref_vel = dh * delta - state.pelvis_velocity[:2]
    xy = tracker.update(ref, ref_vel, dt) + pelvis
    sc = min(max(s, 0.0), 1.0)
    z = step_height * 64.0 * sc ** 3 * (1.0 - sc) ** 3
    yaw = start[3] + h * wrap_angle(goal.yaw - start[3])
    return np.array([xy[0], xy[1], z, yaw])
