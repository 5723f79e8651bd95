"""
ROS 2 node ``footstep_publisher``: publish one footstep plan on ``footsteps``.

The plan comes from a YAML file (parameter ``plan_file``; empty = the
paper's ``config/paper_walk.yaml``) or, with ``generate: true``, from the
generator parameters (distance, turn, step length and width, first foot).
The Path is stamped in the world frame: header.stamp = t0 = now +
``start_delay``, each pose's header.stamp = its absolute touchdown time
(``stamp_touchdowns: false`` leaves them zero, i.e. the planner's default
timing), each pose's frame_id = the stepping foot's frame.  Published once,
latched (reliable, transient local, depth 1), so late subscribers get it.
With ``use_sim_time`` it waits for the first /clock before stamping, then
turns ``use_sim_time`` off: it needs no clock while it keeps the plan latched.
"""

import math
import sys
from typing import Optional

from nav_msgs.msg import Path
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from zmp_lqr_ros.contact_schedule import SoleGeometry, StepTiming
from zmp_lqr_ros.footstep_generator import (
    generate_plan, MAX_GENERATOR_STEP_LENGTH, MAX_STEP_WIDTH)
from zmp_lqr_ros.footstep_plans import FootstepPlan
from zmp_lqr_ros.nodes.footstep_path_messages import steps_to_path
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.resources import config_path
from zmp_lqr_ros.robot.model import STANCE_WIDTH

LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DEFAULT_PLAN = 'paper_walk.yaml'


def _rng(lo: float, hi: float):
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


PARAMETERS = {
    'plan_file': ('', 'Footstep plan YAML (plan_files format); empty = the paper walk '
                      'config/paper_walk.yaml; a bare file name is looked up in config/', None),
    'generate': (False, 'Generate the plan from the parameters below instead of plan_file',
                 None),
    'distance': (2.0, 'Generated plan: distance to walk forward (m, negative = backward)',
                 _rng(-50.0, 50.0)),
    'lateral_distance': (0.0, 'Generated plan: distance to the left (m)', _rng(-20.0, 20.0)),
    'turn_angle_deg': (90.0, 'Generated plan: turn at the end (deg, positive = left)',
                       _rng(-720.0, 720.0)),
    'step_length': (0.25, 'Generated plan: forward step length (m)',
                    _rng(0.01, MAX_GENERATOR_STEP_LENGTH)),
    # the generator's limits: wider than a sole (the feet must not overlap)
    'step_width': (STANCE_WIDTH, 'Generated plan: lateral distance between the sole centres (m)',
                   _rng(SoleGeometry().width, MAX_STEP_WIDTH)),
    'first_foot': ('left', "Generated plan: foot that steps first, 'left' or 'right'", None),
    'single_support_duration': (0.8, 'Generated plan: single support (s)', _rng(0.01, 30.0)),
    'double_support_duration': (0.4, 'Generated plan: double support (s)', _rng(0.01, 30.0)),
    'initial_shift_duration': (1.0, 'Generated plan: initial shift (s)', _rng(0.01, 30.0)),
    'final_settle_duration': (1.0, 'Generated plan: final settle (s)', _rng(0.01, 30.0)),
    'start_delay': (1.0, 'Plan start t0 = now + start_delay (s)', _rng(0.0, 3600.0)),
    'stamp_touchdowns': (True, 'Stamp every pose with its absolute touchdown time', None),
    'world_frame': ('world', 'Frame of the plan', None),
    'left_foot_frame': ('l_foot', 'Pose frame_id of left-foot steps', None),
    'right_foot_frame': ('r_foot', 'Pose frame_id of right-foot steps', None),
}


def resolve_plan_file(name: str) -> str:
    """Return the plan path: '' -> the paper walk; a bare name -> config/<name>."""
    if not name:
        return str(config_path(DEFAULT_PLAN))
    if '/' not in name and not name.startswith('.'):
        candidate = config_path(name)
        if candidate.is_file():
            return str(candidate)
    return name


def plan_to_path(plan: FootstepPlan, t0_ns: int, world_frame: str = 'world',
                 left_frame: str = 'l_foot', right_frame: str = 'r_foot',
                 stamp_touchdowns: bool = True) -> Path:
    """Stamp a plan as a footstep Path (t0 and absolute touchdown times in ns)."""
    if not plan.steps:
        raise ValueError('the plan has no steps')
    touchdown_ns = None
    if stamp_touchdowns:
        reference = plan.zmp_reference(t0=0.0)  # relative times: exact to the ns
        touchdown_ns = [t0_ns + int(round(t * 1e9))
                        for t in reference.schedule.touchdown_times]
    poses = np.array([[f.x, f.y, f.yaw] for f in plan.steps])
    return steps_to_path([f.side for f in plan.steps], poses, world_frame, left_frame,
                         right_frame, t0_ns, touchdown_ns)


class FootstepPublisherNode(Node):
    """Publish one latched footstep plan (see the module docstring)."""

    def __init__(self, node_name: str = 'footstep_publisher', **kwargs):
        """Declare parameters, load or generate the plan, publish it once."""
        super().__init__(node_name, **kwargs)
        for name, (default, description, rng) in PARAMETERS.items():
            d = ParameterDescriptor(description=description)
            if rng:
                d.floating_point_range = rng
            self.declare_parameter(name, default, d)
        self.plan = self._load()
        self.published: Optional[Path] = None
        self.pub = self.create_publisher(Path, 'footsteps', LATCHED_QOS)
        # poll on the steady clock: a sim clock that is held (the bridge waiting for a
        # plan) would never fire a sim-time timer, and the plan would never go out
        self._timer = self.create_timer(0.05, self._try_publish,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._try_publish()

    def _p(self, name: str):
        return self.get_parameter(name).value

    def _load(self) -> FootstepPlan:
        if self._p('generate'):
            timing = StepTiming(self._p('single_support_duration'),
                                self._p('double_support_duration'),
                                self._p('initial_shift_duration'),
                                self._p('final_settle_duration'))
            plan = generate_plan(self._p('distance'), math.radians(self._p('turn_angle_deg')),
                                 step_length=self._p('step_length'),
                                 step_width=self._p('step_width'),
                                 first_foot=self._p('first_foot'),
                                 lateral_distance=self._p('lateral_distance'), timing=timing)
            self.get_logger().info('generated plan: %d steps' % len(plan.steps))
        else:
            path = resolve_plan_file(self._p('plan_file'))
            plan = load_plan(path)
            self.get_logger().info('loaded plan %s: %d steps' % (path, len(plan.steps)))
        return plan

    def _try_publish(self) -> None:
        if self.published is not None:
            return
        now = self.get_clock().now().nanoseconds
        if now == 0:  # use_sim_time and no /clock yet
            return
        t0 = now + int(round(self._p('start_delay') * 1e9))
        self.published = plan_to_path(self.plan, t0, self._p('world_frame'),
                                      self._p('left_foot_frame'), self._p('right_foot_frame'),
                                      self._p('stamp_touchdowns'))
        self.pub.publish(self.published)
        self._timer.cancel()
        self.get_logger().info('published %d footsteps, t0 = %.3f s'
                               % (len(self.published.poses), t0 * 1e-9))
        if self._p('use_sim_time'):
            # the stamp was the only use of the clock: drop the /clock subscription (rclpy
            # does when use_sim_time turns false), or this idle node would wake for every
            # clock message of the walk, and the bridge would deliver each one to it
            self.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, False)])
            self.get_logger().info('plan stamped: /clock no longer needed, use_sim_time off')


def main(args=None) -> None:
    """Publish the plan and keep it latched until Ctrl-C or shutdown."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = FootstepPublisherNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError, ParameterException) as e:  # bad plan file or parameters
        rclpy.logging.get_logger('footstep_publisher').error('cannot publish a plan: %s' % e)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)


if __name__ == '__main__':
    main()
