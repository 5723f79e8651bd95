"""Self-collision in the PyBullet robot: the legs cannot pass through each other."""

import numpy as np
import pybullet
import pytest

from zmp_lqr_ros.robot.model import ACTUATED_JOINTS
from zmp_lqr_ros.robot.simulator import Simulator

pytestmark = pytest.mark.sim


def squeeze_legs(self_collision: bool) -> float:
    """Hold the pelvis in the air, drive both hips inward; return the least leg clearance."""
    sim = Simulator(self_collision=self_collision)
    try:
        sim.reset_standing()
        pelvis, orientation = pybullet.getBasePositionAndOrientation(
            sim.robot, physicsClientId=sim.client)
        lifted = [pelvis[0], pelvis[1], pelvis[2] + 0.3]
        pybullet.resetBasePositionAndOrientation(sim.robot, lifted, orientation,
                                                 physicsClientId=sim.client)
        pybullet.createConstraint(sim.robot, -1, -1, -1, pybullet.JOINT_FIXED, [0, 0, 0],
                                  [0, 0, 0], lifted, childFrameOrientation=orientation,
                                  physicsClientId=sim.client)
        torques = np.zeros(len(ACTUATED_JOINTS))
        torques[ACTUATED_JOINTS.index('l_leg_hpx')] = -250.0     # adduct: toward the right
        torques[ACTUATED_JOINTS.index('r_leg_hpx')] = 250.0
        sim.set_torques(torques)
        least = np.inf
        for _ in range(60):
            sim.step(10)
            least = min(least, sim.leg_clearance()[0])
        return least
    finally:
        sim.close()


def test_standing_robot_has_no_self_contact():
    sim = Simulator()
    try:
        sim.reset_standing()
        sim.step(20)
        assert pybullet.getContactPoints(sim.robot, sim.robot, physicsClientId=sim.client) == ()
        assert sim.leg_clearance()[0] > 0.05
    finally:
        sim.close()


def test_legs_driven_together_meet_instead_of_passing_through():
    with_collision = squeeze_legs(True)
    without = squeeze_legs(False)
    assert -0.01 < with_collision < 0.005       # they met and stayed (nearly) apart
    assert without < -0.03                      # without self-collision they interpenetrate
