"""
The planner node's replanning in one process, for in-process closed loops (benchmarks, tests).

What ``zmp_planner`` does with the bridge's sensing, without ROS: the sensed
sole poses and COM state go into its :class:`~zmp_lqr_ros.replanning.WalkingSession`,
each foot's normal force into its :class:`~zmp_lqr_ros.contact_detection.ContactDetector`
(the node's default threshold, hysteresis and debounce), and the walk is
planned once at its start and replanned at every debounced contact change.
"""

from typing import Sequence, Tuple

import numpy as np

from zmp_lqr_ros.contact_detection import ContactDetector
from zmp_lqr_ros.replanning import WalkingSession
from zmp_lqr_ros.robot.model import SIDES, WALK_COM_HEIGHT
from zmp_lqr_ros.robot.rotations import yaw_of

#: The planner node's defaults (config/planner.yaml): contact threshold (N),
#: hysteresis (N), debounce (s); the LQR weights and the sample period (s).
CONTACT_DETECTION = (50.0, 20.0, 0.01)
SAMPLE_PERIOD_S = 0.2


class InProcessPlanner:
    """Plan a footstep plan at t0, replan at the contact changes of the sensed state."""

    def __init__(self, plan_steps, t0: float):
        self.plan_steps, self.t0 = plan_steps, t0
        self.session = WalkingSession(com_height=WALK_COM_HEIGHT, Q=np.eye(2),
                                      R=1e-3 * np.eye(2), sample_period=SAMPLE_PERIOD_S,
                                      timing=plan_steps.timing)
        self.detectors = {side: ContactDetector(*CONTACT_DETECTION) for side in SIDES}
        self.planned = False

    def update(self, state, t: float, extra_changes: Sequence[Tuple[str, bool, float]] = ()):
        """
        Take one sensing sample (a RobotState at time t); return a new Replan or None.

        ``extra_changes``: (side, in_contact, time) events added to the detected ones.
        """
        session = self.session
        for side in SIDES:
            sole = state.sole_positions[side]
            session.update_foot_pose(side, sole[0], sole[1], sole[2],
                                     yaw_of(state.sole_rotations[side]), t)
        session.update_com_state(np.concatenate([state.com_position[:2],
                                                 state.com_velocity[:2]]), stamp=t)
        changes = [(side,) + event for side in SIDES for event in
                   [self.detectors[side].update(state.contacts[side].normal_force, t)] if event]
        changes += list(extra_changes)
        if not self.planned:
            if t < self.t0:
                return None
            self.planned = True
            session.contact = {side: True for side in SIDES}
            return session.set_plan(self.plan_steps.steps, t0=self.t0, now=t)
        if not changes:
            return None
        for side, in_contact, when in changes:
            session.contact_changed(side, in_contact, when)
        return session.replan(t, 'contact') if session.active(t) else None
