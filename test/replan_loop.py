"""
Test helper: the closed loop with the planner's replanning, in one process, no ROS.

PyBulletBackend (QP, estimated state) walks a plan that the planner's own
WalkingSession replans at every debounced contact change, detected from the
estimated foot forces by the planner's ContactDetector, on the sensing the
bridge publishes at 250 Hz. Options stand for what the nodes add: a stretch
of time during which the planner receives nothing (its replans stop), and
injected contact events.
"""

from sim_plans import SampledPlan
from zmp_lqr_ros.in_process_planner import InProcessPlanner
from zmp_lqr_ros.robot.sensors import SensorParameters
from zmp_lqr_ros.robot.sim_backend import PyBulletBackend

SENSING_EVERY = 4        # control ticks (1 kHz physics) per planner input: 250 Hz


def walk_replanned(plan_steps, seed: int, t0: float = 1.0, foot_tracking_gain_scale=1.0,
                   t_end=None, planner_deaf=None, injected=None, check=None):
    """
    Walk plan_steps from t0 with replanning; return (fall time or None, backend touchdowns).

    planner_deaf: (start, end), the planner receives no sensing in between;
    injected: {time: (side, in_contact)} extra contact events for the planner;
    check(t, session): called after the planner's update at each of its inputs.
    """
    left, right = plan_steps.initial_left, plan_steps.initial_right
    midline = (0.5 * (left.x + right.x), 0.5 * (left.y + right.y), left.yaw)
    backend = PyBulletBackend(initial_pose=midline, controller='qp',
                              sensor_parameters=SensorParameters(seed=seed),
                              foot_tracking_gain_scale=foot_tracking_gain_scale)
    planner = InProcessPlanner(plan_steps, t0)
    injected = injected or {}
    schedule = plan_steps.zmp_reference(t0=t0).schedule
    t_end = schedule.t_final + 0.5 if t_end is None else t_end
    plan, t, tick = None, 0.0, 0
    try:
        while t < t_end:
            backend.step(t, plan, schedule if plan is not None else None)
            tick += 1
            t = round(tick * backend.dt, 9)
            if backend.fall_reason() is not None:
                return t, backend.controller.touchdowns
            if tick % SENSING_EVERY or (planner_deaf and planner_deaf[0] <= t < planner_deaf[1]):
                continue
            state = backend.sense()
            extra = [injected[t] + (t,)] if t in injected else []
            replan = planner.update(state, t, extra)
            if replan is not None:
                plan = SampledPlan(replan.plan)
            if check is not None:
                check(t, planner.session)
        return None, backend.controller.touchdowns
    finally:
        backend.close()
