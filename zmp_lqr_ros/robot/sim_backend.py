"""
The simulated robot as the bridge drives it: PyBullet physics plus the walking controller.

Pure Python (no ROS): :class:`PyBulletBackend` steps the simulator at a fixed
rate, runs the whole-body controller on the sensed state every control
period with the plan it is given (anything with ``at(t)``, ``zmp(t)``,
``t_start``, ``K1``, ``S1`` and ``zmp_final`` as
``trajectory_interpolation.MessagePlan`` has them) and the contact
schedule, and reports the sensed state. The ``atlas_bridge`` node owns one
and feeds it what its topics carry.

Sensing (``sensing='estimated'``, the default): every control tick the
sensors (robot.sensors) sample the simulator's true state and the state
estimator (estimation.state_estimator) turns the readings into the
RobotState the controller and :meth:`PyBulletBackend.sense` use; the truth
is only available from :meth:`PyBulletBackend.ground_truth`, for analysis.
``sensing='ideal'`` gives the controller the simulator's state itself (and
exact readings, for the bridge's joint_states and imu/data).
"""

import math
import time

import numpy as np

from zmp_lqr_ros.contact_schedule import Footstep, StepTiming
from zmp_lqr_ros.estimation.state_estimator import EstimatorParameters, StateEstimator
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.robot.model import ACTUATED_JOINTS, SIDES, STANCE_WIDTH
from zmp_lqr_ros.robot.reference_sample import ReferenceSample
from zmp_lqr_ros.robot.rotations import yaw_of
from zmp_lqr_ros.robot.sensors import RobotSensors, SensorParameters
from zmp_lqr_ros.robot.walking_controller import WalkingController

#: Physics time the robot stands before the clock starts (s).
SETTLE_TIME = 0.05
SENSING_MODES = ('estimated', 'ideal')
#: The whole-body controllers: the QP of robot.qp_controller (pin and proxsuite, imported
#: only when chosen) and the quasi-static J^T controller of robot.walking_controller.
CONTROLLERS = ('qp', 'jacobian_transpose')
#: Control ticks kept for the tick-time statistics.
TICK_HISTORY = 4096
#: Joint damping (N m s/rad) applied for a tick whose controller raised (e.g. the leg IK of
#: a fallen robot has no solution): the robot goes limp and damped instead of the bridge
#: stopping; the errors are counted and reported (controller_errors).
FALLBACK_JOINT_DAMPING = 20.0


def make_controller(name: str, control_period: float, foot_tracking_gain_scale: float,
                    feedback_gain_scale: float, friction: float):
    """Return a whole-body controller by name (see CONTROLLERS)."""
    if name == 'qp':
        try:
            from zmp_lqr_ros.robot.qp_controller import QpController   # pin, proxsuite
        except ImportError as err:
            raise ValueError(f"controller 'qp' needs pin and proxsuite (the sim extra): "
                             f'{err}') from None
        return QpController(control_period=control_period, friction=friction,
                            foot_tracking_gain_scale=foot_tracking_gain_scale,
                            feedback_gain_scale=feedback_gain_scale)
    if name == 'jacobian_transpose':
        return WalkingController(control_period=control_period,
                                 foot_tracking_gain_scale=foot_tracking_gain_scale,
                                 feedback_gain_scale=feedback_gain_scale)
    raise ValueError(f'controller must be one of {CONTROLLERS}, got {name!r}')


class PyBulletBackend:
    """
    The PyBullet robot (robot.simulator) and the whole-body walking controller.

    Physics at ``rate`` Hz; the controller runs every ``control_period`` s and
    its torques are held in between. Before the first plan the robot stands:
    the controller gets a standing reference (ReferenceSample.hold: COM over
    the feet midpoint, u = K1 (x - [mid; 0])) and a double-support schedule.
    """

    def __init__(self, gui: bool = False, rate: int = 1000, initial_pose=(0.0, 0.0, 0.0),
                 stance_width: float = STANCE_WIDTH, fall_height: float = 0.55,
                 fall_tilt: float = math.radians(40.0), control_period: float = 0.002,
                 foot_tracking_gain_scale: float = 1.0, feedback_gain_scale: float = 1.0,
                 sensing: str = 'estimated', sensor_parameters: SensorParameters = None,
                 estimator_parameters: EstimatorParameters = None,
                 controller: str = 'qp'):
        """Create the simulator (robot standing at ``initial_pose``) and the controller."""
        import pybullet
        from zmp_lqr_ros.robot.simulator import Simulator   # imports pybullet
        if sensing not in SENSING_MODES:
            raise ValueError(f'sensing must be one of {SENSING_MODES}, got {sensing!r}')
        self.sensing = sensing
        if controller not in CONTROLLERS:
            raise ValueError(f'controller must be one of {CONTROLLERS}, got {controller!r}')
        self.dt = 1.0 / float(rate)
        self.sim = Simulator(gui=gui, time_step=self.dt, fall_pelvis_height=fall_height,
                             fall_tilt=fall_tilt)
        x, y, yaw = (float(v) for v in initial_pose)
        half = 0.5 * stance_width
        left = (x - half * math.sin(yaw), y + half * math.cos(yaw), yaw)
        right = (x + half * math.sin(yaw), y - half * math.cos(yaw), yaw)
        state = self.sim.reset_standing(left, right)
        self.joint_names = list(ACTUATED_JOINTS)
        self.torques = np.zeros(len(self.joint_names))
        self.control_every = max(1, int(round(control_period / self.dt)))
        period = self.control_every * self.dt
        if sensing == 'ideal':
            sensor_parameters = SensorParameters.ideal()     # exact readings, no delay
        self.sensors = RobotSensors(sensor_parameters, period)
        self.estimator = StateEstimator(estimator_parameters, period)
        self.readings = None
        self._initial_feet = {'left': left, 'right': right}
        state = self._estimate(reset=True)
        self.controller_name = controller
        self.controller_rate = 1.0 / (self.control_every * self.dt)
        # the ground's and the soles' friction combine by product in PyBullet
        friction = (pybullet.getDynamicsInfo(self.sim.ground, -1, self.sim.client)[1]
                    * pybullet.getDynamicsInfo(self.sim.robot, self.sim.foot_link_ids['left'],
                                               self.sim.client)[1])
        self.controller = make_controller(controller, self.control_every * self.dt,
                                          foot_tracking_gain_scale, feedback_gain_scale,
                                          friction)
        self._tick_ms = np.zeros(TICK_HISTORY)
        self._tick_count = 0
        self.controller_errors = 0
        self.last_controller_error = ''
        self.control_stopped = False
        self.controller.reset(state)
        feet = {s: Footstep(s, float(state.sole_positions[s][0]),
                            float(state.sole_positions[s][1]), yaw_of(state.sole_rotations[s]))
                for s in SIDES}
        self._stand_schedule = build_zmp_reference(feet['left'], feet['right'], [],
                                                   StepTiming()).schedule
        self._stand_mid = 0.5 * (feet['left'].position + feet['right'].position)
        self._ticks = 0
        # Settle on the soles before the clock starts: right after the reset a foot can
        # read no contact force yet, which the contact detectors would take for a lift-off
        # and a touchdown at the start of every run.
        for _ in range(int(round(SETTLE_TIME / self.dt))):
            self.step(0.0, None, None)
        self.sim.time = 0.0
        self._ticks = 0
        self._tick_count = 0
        self.controller.reset(self._estimated)

    def set_gains(self, foot_tracking_gain_scale: float) -> None:
        """Scale the swing-foot position tracking gains (from the next swing on)."""
        self.controller.foot_tracking_gain_scale = float(foot_tracking_gain_scale)

    def set_feedback_gain_scale(self, scale: float) -> None:
        """Scale the LQR feedback about the nominal COM state."""
        self.controller.feedback_gain_scale = float(scale)

    def _estimate(self, reset: bool = False):
        """Sample the sensors and run the estimator (or pass the truth through, if ideal)."""
        # the sensors read no COM: the simulator's is computed only for the ideal sensing
        truth = self.sim.state(with_com=self.sensing == 'ideal')
        self.readings = self.sensors.sample(truth, self.torques)
        if self.sensing == 'ideal':
            self._estimated = truth
            return truth
        if reset:
            self._estimated = self.estimator.reset(self.readings, self._initial_feet)
        else:
            self._estimated = self.estimator.update(self.readings)
        return self._estimated

    def sense(self):
        """Return the RobotState the controller works on (estimated, or the truth if ideal)."""
        return self._estimated

    def ground_truth(self):
        """Return the simulator's true RobotState (for analysis and ground_truth topics)."""
        return self.sim.state()

    def _sample(self, t: float, plan):
        if plan is None:
            return ReferenceSample.hold(t, self._stand_mid)
        if t < plan.t_start:
            # a plan stamped in the future (footstep_publisher's start_delay): stand until
            # it starts, or the first k2 (which previews the first shift) moves the COM early
            return ReferenceSample.hold(t, plan.zmp(plan.t_start), plan.K1, plan.S1)
        point = plan.at(t)
        return ReferenceSample(t, point.com, point.com_velocity, point.com_acceleration,
                               point.zmp, point.k2, point.s2, plan.K1, plan.S1, plan.zmp_final)

    def step(self, t: float, plan, schedule) -> None:
        """Run the controller on the sensed state (every control period), then one step."""
        if self._ticks % self.control_every == 0:
            if schedule is None:
                plan = None
            sample = self._sample(t, plan)
            start = time.perf_counter()
            state = self._estimate()
            if self.control_stopped:
                tau = -FALLBACK_JOINT_DAMPING * np.asarray(state.qd, float)
            else:
                try:
                    tau = self.controller.update(state, sample,
                                                 schedule if schedule is not None
                                                 else self._stand_schedule)
                except (ValueError, ArithmeticError, np.linalg.LinAlgError) as err:
                    self.controller_errors += 1
                    self.last_controller_error = f'{type(err).__name__}: {err}'
                    tau = -FALLBACK_JOINT_DAMPING * np.asarray(state.qd, float)
            self._tick_ms[self._tick_count % TICK_HISTORY] = 1e3 * (time.perf_counter() - start)
            self._tick_count += 1
            self.torques = self.sim.set_torques(tau)
        self._ticks += 1
        self.sim.step()

    def controller_stats(self) -> dict:
        """Return the controller name, rate (Hz), tick ms (median, p99), QP solve ms, failures."""
        ticks = self._tick_ms[:min(self._tick_count, TICK_HISTORY)]
        solve = getattr(self.controller, 'solve_ms_median', None)
        return {'controller': self.controller_name, 'controller_rate_hz': self.controller_rate,
                'controller_tick_ms_median': float(np.median(ticks)) if len(ticks) else math.nan,
                'controller_tick_ms_p99': (float(np.percentile(ticks, 99)) if len(ticks)
                                           else math.nan),
                'qp_solve_ms_median': solve() if solve is not None else math.nan,
                'qp_failures': int(getattr(self.controller, 'qp_failures', 0)),
                'controller_errors': self.controller_errors}

    def push(self, force, duration: float) -> None:
        """Push the pelvis with a world-frame force for ``duration`` s."""
        self.sim.push(force, duration)

    def fall_reason(self):
        """Return why the robot fell, or None."""
        return self.sim.fall_reason()

    def stop_control(self) -> None:
        """
        Stop the whole-body controller for good (the robot fell): damped joints only.

        Every later control tick applies -FALLBACK_JOINT_DAMPING * qd. The QP on a
        robot lying on the ground fails tick after tick, each failure re-initializing
        the solver: in 3 of 5 fallen QP runs that had slowed the simulation to about
        0.05x real time (doc/demo.md#measured).
        """
        self.control_stopped = True

    def close(self) -> None:
        """Disconnect PyBullet."""
        self.sim.close()
