"""
ROS 2 node ``zmp_planner``: footstep plans and sensed contacts in, COM reference and gains out.

Subscribes (relative names): ``footsteps`` (nav_msgs/Path, reliable +
transient local), ``left_foot/pose``, ``right_foot/pose``
(geometry_msgs/PoseStamped), ``left_foot/wrench``, ``right_foot/wrench``
(geometry_msgs/WrenchStamped), ``com_state`` (nav_msgs/Odometry); sensor
topics use the sensor-data QoS (best effort, keep last), which matches
reliable and best-effort publishers alike.

Publishes (reliable, transient local, depth 1): ``com_reference``
(trajectory_msgs/MultiDOFJointTrajectory), ``lqr_gains``
(trajectory_msgs/JointTrajectory), ``com_reference_path`` and
``zmp_reference_path`` (nav_msgs/Path, for RViz), ``footstep_markers``
(visualization_msgs/MarkerArray); and ``diagnostics``
(diagnostic_msgs/DiagnosticArray).  See doc/planner_node.md for every field.

A new plan is planned at once from the current COM state and feet; every
debounced contact change (touchdown or lift-off) replans from now with the
sensed feet (S1 is never re-solved; only changing com_height, gravity,
zmp_weight or input_weight builds a new ZmpLqr).  All logic lives in
:mod:`zmp_lqr_ros.replanning`; this node converts messages and publishes.

Threads and callback groups.  ``main`` spins rclpy's C++ events executor
(:mod:`zmp_lqr_ros.nodes.executors`): one thread dispatches every callback,
at about a tenth of the CPU of rclpy's Python executors, which took 0.6 CPU s
per second at the bridge's sensing rates (doc/bridge.md#executors).  A
contact change replans inline in the wrench callback, because a hand-off to
another callback costs 130-180 us in rclpy (measured: about half of the whole
replan) and that latency is what the bridge waits for.  That inline replan is
bounded: at most one per ``min_replan_interval`` (changes in between are
coalesced into one deferred replan by a timer).  The sensor subscriptions
keep their own mutually exclusive callback group and a lock guards the
session, so the node stays correct under a multi-threaded executor (a host
application may add it to one); the sensor callbacks' stores are single
reference assignments, which need none.
"""

import collections
import math
import sys
import threading
import time
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, qos_profile_sensor_data,
                       ReliabilityPolicy)
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from zmp_lqr_ros.contact_detection import ContactDetector
from zmp_lqr_ros.contact_schedule import Footstep, SIDES
from zmp_lqr_ros.nodes.executors import make_executor, spin_until_shutdown
from zmp_lqr_ros.nodes.footstep_path_messages import path_pose_count, path_to_steps
from zmp_lqr_ros.nodes.monitoring_messages import diagnostic_array, footstep_markers
from zmp_lqr_ros.nodes.plan_cdr_writers import (cdr_self_test, com_reference_to_cdr,
                                                lqr_gains_to_cdr, path_to_cdr)
from zmp_lqr_ros.nodes.plan_messages import (com_reference_to_msg, lqr_gains_to_msg, path_to_msg,
                                             TrajectoryArrays)
from zmp_lqr_ros.nodes.sensing_messages import (com_state_from_cdr, normal_force_from_cdr,
                                                pose_from_cdr)
from zmp_lqr_ros.planner_parameters import (CONSTRAINTS, default_feet, has_integer_range,
                                            LQR_PARAMETERS, normalized, PARAMETERS, plan_limits,
                                            step_timing, TIMING_PARAMETERS, validate_config,
                                            weight_matrix)
from zmp_lqr_ros.planner_statistics import last_latency_values, latency_summary
from zmp_lqr_ros.replanning import WalkingSession
from zmp_lqr_ros.support_violations import support_polygon_violations
from zmp_lqr_ros.trajectory_samples import LEFT_LIMIT_NS, Replan

NODE_NAME = 'zmp_planner'

LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _float_range(lo: float, hi: float) -> List[FloatingPointRange]:
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def _int_range(lo: int, hi: int) -> List[IntegerRange]:
    return [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]


class ZmpPlannerNode(Node):
    """The planner node (see the module docstring)."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs):
        """Declare parameters, build the session, create topics and timers."""
        super().__init__(node_name, **kwargs)
        for name, (default, description, rng) in PARAMETERS.items():
            descriptor = ParameterDescriptor(description=description,
                                             additional_constraints=CONSTRAINTS.get(name, ''))
            if has_integer_range(name):
                descriptor.integer_range = _int_range(*rng)
            elif rng:
                descriptor.floating_point_range = _float_range(*rng)
            if isinstance(default, list):
                descriptor.type = ParameterType.PARAMETER_DOUBLE_ARRAY
            self.declare_parameter(name, default, descriptor)
        self.cfg = {name: normalized(name, self.get_parameter(name).value)
                    for name in PARAMETERS}
        validate_config(self.cfg)  # an invalid params file stops the node here
        cfg = self.cfg
        self.session = WalkingSession(
            com_height=cfg['com_height'], Q=weight_matrix(cfg['zmp_weight'], 'zmp_weight'),
            R=weight_matrix(cfg['input_weight'], 'input_weight'), gravity=cfg['gravity'],
            timing=step_timing(cfg), interpolation=cfg['interpolation'],
            sample_period=cfg['sample_period'], limits=plan_limits(cfg), **default_feet(cfg))
        self.session.set_max_state_age(self.cfg['max_state_age'])
        self.detectors = {side: ContactDetector(self.cfg['contact_force_threshold'],
                                                self.cfg['contact_force_hysteresis'],
                                                self.cfg['contact_debounce'])
                          for side in SIDES}
        mismatch = cdr_self_test()
        self.fast_serialization = mismatch is None
        if mismatch:
            self.get_logger().warn('CDR fast path disabled (%s): publishing message objects'
                                   % mismatch)
        self._epoch_ns: Optional[int] = None
        self.replans = 0
        self.wrench_count = 0
        self.errors = 0
        self.last_error = ''
        self.last_error_ns = 0
        self.last_cause = ''
        self.last_latency: Dict[str, float] = {}
        self.latencies: List[Dict[str, float]] = []  # per replan, bounded (see _publish)
        self.warnings: Dict[str, str] = {}
        self._markers_dirty = False
        self._last_markers = -math.inf
        self._diag_error_wall = -math.inf
        self._diag_error_text = ''
        # contact changes: (side, in_contact, time), appended by the wrench callback and
        # applied to the session by whoever holds the lock next
        self._contact_events: collections.deque = collections.deque()
        self._pending_cause: Optional[str] = None
        self._coalesced = 0
        self._last_contact_replan = -math.inf
        self.contact_changes = 0
        self.coalesced_replans = 0
        self.deferred_replans = 0
        self.path_seconds = 0.0
        # per thread: the CPU time at the input that started a replan (wall - CPU = waiting)
        self._replan_clock = threading.local()
        self._lock = threading.Lock()

        self.pub_com = self.create_publisher(MultiDOFJointTrajectory, 'com_reference',
                                             LATCHED_QOS)
        self.pub_gains = self.create_publisher(JointTrajectory, 'lqr_gains', LATCHED_QOS)
        self.pub_com_path = self.create_publisher(Path, 'com_reference_path', LATCHED_QOS)
        self.pub_zmp_path = self.create_publisher(Path, 'zmp_reference_path', LATCHED_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, 'footstep_markers', LATCHED_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        # planning group: the node's default group (footsteps, parameters, timers)
        self.create_subscription(Path, 'footsteps', self._on_footsteps_raw, LATCHED_QOS,
                                 raw=True)
        sensors = MutuallyExclusiveCallbackGroup()
        # serialized (raw): read from the CDR bytes, a few us instead of the 20-60 us of a
        # rclpy message object, at 250 Hz per topic
        for side in SIDES:
            self.create_subscription(PoseStamped, '%s_foot/pose' % side,
                                     lambda m, s=side: self._on_pose(s, m),
                                     qos_profile_sensor_data, callback_group=sensors, raw=True)
            self.create_subscription(WrenchStamped, '%s_foot/wrench' % side,
                                     lambda m, s=side: self._on_wrench(s, m),
                                     qos_profile_sensor_data, callback_group=sensors, raw=True)
        self.create_subscription(Odometry, 'com_state', self._on_com_state,
                                 qos_profile_sensor_data, callback_group=sensors, raw=True)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._diag_timer = self.create_timer(self.cfg['diagnostics_period'],
                                             self._publish_diagnostics)
        self._marker_timer = self.create_timer(self.cfg['markers_period'],
                                               self._publish_markers_if_dirty)
        self._replan_timer = self.create_timer(self.cfg['min_replan_interval'],
                                               self._replan_deferred)
        self.get_logger().info(
            'zmp_planner ready: com_height %.3f m, sample_period %.3f s, %s ZMP, %s'
            % (self.cfg['com_height'], self.cfg['sample_period'], self.cfg['interpolation'],
               'CDR fast path' if self.fast_serialization else 'message objects'))

    # ------------------------------------------------------------- helpers

    def now_ns(self) -> int:
        """Return the node clock's time in ns (simulated time with use_sim_time)."""
        return self.get_clock().now().nanoseconds

    def _t(self, ns: int) -> float:
        """Seconds on the session's time axis (relative to the node's epoch)."""
        if self._epoch_ns is None:
            self._epoch_ns = int(ns)
        return (int(ns) - self._epoch_ns) * 1e-9

    def _ns(self, t: float) -> int:
        return self._epoch_ns + int(round(t * 1e9))

    def _error(self, what: str, error: Exception) -> None:
        """Log a bad input, count it, publish an ERROR diagnostic (repeats at most 20/s)."""
        self.errors += 1
        self.last_error = '%s: %s' % (what, error)
        self.last_error_ns = self.now_ns()
        self.get_logger().error(self.last_error, throttle_duration_sec=1.0)
        wall = time.monotonic()
        if wall - self._diag_error_wall >= 0.05 or self.last_error != self._diag_error_text:
            self._diag_error_wall = wall
            self._diag_error_text = self.last_error
            self._publish_diagnostics(level='ERROR', message=self.last_error)

    # ------------------------------------------------------------ callbacks

    def _on_footsteps_raw(self, data: bytes) -> None:
        """Check the pose count of a serialized plan first, then decode it."""
        received = self._start_clock()
        try:
            # the peek only understands little-endian CDR; anything else is decoded fully
            count = path_pose_count(data) if data[:2] == b'\x00\x01' else 0
            if count > int(self.cfg['max_steps']):
                raise ValueError('footstep plan has %d poses, more than max_steps = %d'
                                 % (count, int(self.cfg['max_steps'])))
            msg = deserialize_message(data, Path)
        except Exception as e:  # noqa: B902 - any undecodable plan is a bad input
            self._error('rejected footstep plan', e)
            return
        self._on_footsteps(msg, received)

    def _on_footsteps(self, msg: Path, received: Optional[float] = None) -> None:
        received = self._start_clock() if received is None else received
        with self._lock:
            replan = self._new_plan(msg, received)
        if replan is not None:
            self._check_support(replan)   # outside the lock: not on any latency path
            self._publish_diagnostics()

    def _new_plan(self, msg: Path, received: float) -> Optional[Replan]:
        now_ns = self.now_ns()
        self._apply_contact_events(self._t(now_ns))  # contact states current for the plan
        try:
            decoded = path_to_steps(msg, self.cfg['world_frame'],
                                    self.cfg['left_foot_frame'],
                                    self.cfg['right_foot_frame'],
                                    int(self.cfg['max_steps']))
            steps = [Footstep(side, p[0], p[1], p[3])
                     for side, p in zip(decoded.sides, decoded.poses)]
            t0_ns = decoded.t0_ns or now_ns
            now = self._t(now_ns)
            touchdown = [self._t(ns) if ns else None for ns in decoded.touchdown_ns]
            self._update_feet_warnings()
            replan = self.session.set_plan(steps, self._t(t0_ns), now, touchdown)
        except ValueError as e:
            self._error('rejected footstep plan', e)
            return None  # a pending contact replan of the old plan stays pending
        self._replan_covers_pending()
        self.get_logger().info('new footstep plan: %d steps, start %.3f s, %d points'
                               % (len(steps), t0_ns * 1e-9, replan.samples.offsets_ns.size))
        self._publish(replan, received)
        return replan

    def _update_feet_warnings(self) -> None:
        missing = [s for s in SIDES if self.session.sensed[s] is None]
        if missing:
            text = ('no pose received yet for the %s foot: planning from the default '
                    'placement (parameters default_*_foot)' % ' and '.join(missing))
            if self.warnings.get('feet') != text:
                self.get_logger().warn(text)
            self.warnings['feet'] = text
        else:
            self.warnings.pop('feet', None)

    def _stamp_ns(self, stamp_ns: int) -> float:
        """Session time of a stamp in ns (zero means now)."""
        return self._t(stamp_ns or self.now_ns())

    # sensor group: parse, validate, store (single assignments), detect contacts

    def _on_pose(self, side: str, data: bytes) -> None:
        try:
            stamp_ns, (x, y, z, yaw) = pose_from_cdr(data, self.cfg['world_frame'],
                                                     '%s_foot/pose' % side)
            self.session.update_foot_pose(side, x, y, z, yaw, self._stamp_ns(stamp_ns))
        except ValueError as e:
            self._error('ignored %s foot pose' % side, e)

    def _on_com_state(self, data: bytes) -> None:
        try:
            stamp_ns, x0, z = com_state_from_cdr(data, self.cfg['world_frame'])
            self.session.update_com_state(x0, z, self._stamp_ns(stamp_ns))
        except ValueError as e:
            self._error('ignored com_state', e)

    def _on_wrench(self, side: str, data: bytes) -> None:
        received = self._start_clock()
        self.wrench_count += 1
        try:
            stamp_ns, force, _ = normal_force_from_cdr(data, '%s_foot/wrench' % side)
        except ValueError as e:
            self._error('ignored %s foot wrench' % side, e)
            return
        detector = self.detectors[side]
        event = detector.update(force, self._stamp_ns(stamp_ns))
        if event is None:
            if self.session.contact[side] is None:
                self.session.contact[side] = detector.in_contact  # first sample: no event
            return
        self.contact_changes += 1
        self._contact_events.append((side,) + event)
        # inline replan unless the planning group holds the session (it then replans these
        # events itself, through the deferred-replan timer)
        if self._lock.acquire(blocking=False):
            try:
                self._replan_on_contacts(received)
            finally:
                self._lock.release()

    # contact replans: rate limited and coalesced (call with the lock held)

    def _apply_contact_events(self, now: float) -> None:
        """Apply the queued contact changes to the session; remember the replan they ask."""
        while self._contact_events:
            side, in_contact, t_event = self._contact_events.popleft()
            active = self.session.contact_changed(side, in_contact, min(t_event, now))
            if active and self.cfg['replan_on_contact']:
                if self._pending_cause is not None:
                    self._coalesced += 1
                self._pending_cause = '%s %s' % (side, 'touchdown' if in_contact else 'lift-off')

    def _replan_covers_pending(self) -> None:
        """Mark the contact changes waiting for the rate limit as covered by this replan."""
        self._pending_cause = None
        self._coalesced = 0

    def _replan_on_contacts(self, received: Optional[float]) -> None:
        """Apply queued changes; replan once for all of them if the rate limit allows."""
        now = self._t(self.now_ns())
        self._apply_contact_events(now)
        if self._pending_cause is None:
            return
        if now - self._last_contact_replan < self.cfg['min_replan_interval']:
            return  # coalesced: the deferred-replan timer replans at the interval's end
        cause = self._pending_cause
        if self._coalesced:
            cause += ' (and %d earlier changes, coalesced)' % self._coalesced
            self.coalesced_replans += 1
        self._pending_cause = None
        self._coalesced = 0
        if not self.session.active(now):
            return
        self._last_contact_replan = now
        try:
            replan = self.session.replan(now, cause)
        except ValueError as e:
            self._error('replan after %s failed' % cause, e)
            return
        self._publish(replan, time.perf_counter() if received is None else received,
                      record_latency=received is not None)

    def _replan_deferred(self) -> None:
        """Timer (planning group): replan the changes that the rate limit held back."""
        if not self._contact_events and self._pending_cause is None:
            return
        with self._lock:
            before = self.replans
            self._replan_on_contacts(None)
            self.deferred_replans += self.replans - before

    def _on_set_parameters(self, params) -> SetParametersResult:
        cfg = dict(self.cfg)
        for p in params:
            if p.name in cfg:
                cfg[p.name] = normalized(p.name, p.value)
        try:
            validate_config(cfg)
            changed = {k for k in cfg if cfg[k] != self.cfg[k]}
            with self._lock:
                replan = self._apply(cfg, changed)
        except (ValueError, TypeError) as e:
            reason = 'invalid parameters: %s' % e
            self._error('rejected parameter update', e)
            return SetParametersResult(successful=False, reason=reason)
        if replan is not None:
            self._check_support(replan)   # after publishing, outside the lock
        return SetParametersResult(successful=True)

    def _apply(self, cfg, changed) -> Optional[Replan]:
        """Apply a validated configuration (ValueError leaves everything unchanged)."""
        s = self.session
        replan_needed = False
        if changed & set(TIMING_PARAMETERS):
            s.set_timing(step_timing(cfg))  # the only step that can still fail
            replan_needed = True
        if changed & set(LQR_PARAMETERS):
            s.configure_lqr(cfg['com_height'], weight_matrix(cfg['zmp_weight'], 'zmp_weight'),
                            weight_matrix(cfg['input_weight'], 'input_weight'), cfg['gravity'])
            replan_needed = True
        if 'interpolation' in changed:
            s.set_interpolation(cfg['interpolation'])
            replan_needed = True
        if 'sample_period' in changed:
            s.set_sample_period(cfg['sample_period'])
            replan_needed = True
        s.set_limits(plan_limits(cfg))
        s.set_max_state_age(cfg['max_state_age'])
        feet = default_feet(cfg)
        s.default_feet = {'left': feet['default_left'], 'right': feet['default_right']}
        for d in self.detectors.values():
            d.configure(cfg['contact_force_threshold'], cfg['contact_force_hysteresis'],
                        cfg['contact_debounce'])
        self.cfg = cfg
        if 'diagnostics_period' in changed:
            self._diag_timer.cancel()
            self._diag_timer = self.create_timer(cfg['diagnostics_period'],
                                                 self._publish_diagnostics)
        if 'markers_period' in changed:
            self._marker_timer.cancel()
            self._marker_timer = self.create_timer(cfg['markers_period'],
                                                   self._publish_markers_if_dirty)
        if 'min_replan_interval' in changed:
            self._replan_timer.cancel()
            self._replan_timer = self.create_timer(cfg['min_replan_interval'],
                                                   self._replan_deferred)
        if replan_needed and s.has_plan:
            now = self._t(self.now_ns())
            self._apply_contact_events(now)
            if s.active(now):
                received = self._start_clock()
                try:
                    replan = s.replan(now, 'parameters: ' + ', '.join(sorted(changed)))
                except ValueError as e:
                    self._error('replan after parameter change failed', e)
                    return None
                self._replan_covers_pending()
                self._publish(replan, received)
                return replan
        return None

    # ------------------------------------------------------------ publishing

    def _start_clock(self) -> float:
        """Start timing a possible replan in this thread: return the wall clock (s)."""
        wall = time.perf_counter()
        self._replan_clock.cpu = time.thread_time()   # read inside the wall interval
        return wall

    def _arrays(self, replan: Replan) -> TrajectoryArrays:
        s = replan.samples
        return TrajectoryArrays(
            self._epoch_ns + s.start_ns, s.offsets_ns, s.com, s.com_velocity,
            s.com_acceleration, s.zmp, s.zmp_velocity, s.zmp_acceleration, s.com_z, s.gains,
            zmp_z=s.ground_z)

    def _publish(self, replan: Replan, received: float, record_latency: bool = True) -> None:
        """Publish com_reference and lqr_gains of a replan (record the latency), then paths."""
        c0 = time.perf_counter()
        arrays = self._arrays(replan)
        frame = self.cfg['world_frame']
        if self.fast_serialization:
            com = com_reference_to_cdr(arrays, frame)
            gains = lqr_gains_to_cdr(arrays, frame)
        else:
            com = com_reference_to_msg(arrays, frame)
            gains = lqr_gains_to_msg(arrays, frame)
        c1 = time.perf_counter()
        self.pub_com.publish(com)
        self.pub_gains.publish(gains)
        cpu_end = time.thread_time()
        c2 = time.perf_counter()
        cpu = cpu_end - getattr(self._replan_clock, 'cpu', cpu_end)
        self.replans += 1
        self.last_cause = replan.cause
        latency = dict(replan.durations)
        latency['message'] = c1 - c0
        latency['publish'] = c2 - c1
        latency['total'] = c2 - received
        latency['cpu'] = cpu
        if record_latency:  # a deferred replan's wait is the rate limit's, not a latency
            self.last_latency = latency
            self.latencies.append(latency)
            if len(self.latencies) > 10000:
                del self.latencies[:5000]
        self._markers_dirty = True
        self._publish_paths(arrays, replan)
        self.path_seconds = time.perf_counter() - c2
        # after a solved plan: the placement responses that later replans restart from
        if not self.session.prepare_responses() and self.session.responses_error:
            self._error('placement responses (replans keep solving)',
                        ValueError(self.session.responses_error))

    def _publish_paths(self, arrays: TrajectoryArrays, replan: Replan) -> None:
        """Publish com_reference_path and zmp_reference_path (RViz) at the plan's points."""
        frame = self.cfg['world_frame']
        keep = self._path_points(arrays.offsets_ns)
        offsets = arrays.offsets_ns[keep]
        build = path_to_cdr if self.fast_serialization else path_to_msg
        self.pub_com_path.publish(build(arrays.stamp_ns, frame, offsets, arrays.com[keep],
                                        arrays.com_z))
        self.pub_zmp_path.publish(build(arrays.stamp_ns, frame, offsets, arrays.zmp[keep],
                                        arrays.zmp_z))

    @staticmethod
    def _path_points(offsets_ns: np.ndarray) -> np.ndarray:
        """Mask of the points without the left-limit points (1 us before a break)."""
        keep = np.ones(offsets_ns.size, dtype=bool)
        keep[:-1] = np.diff(offsets_ns) > LEFT_LIMIT_NS
        return keep

    def _check_support(self, replan: Replan) -> None:
        """Warn while the plan's ZMP reference leaves the support polygon (cubic overshoot)."""
        violations = support_polygon_violations(replan.reference)
        if not violations:
            self.warnings.pop('zmp_support', None)
            return
        text = ('the %s ZMP reference leaves the support polygon %d times, by up to %.1f cm: '
                'a controller that keeps the centre of pressure in the soles cannot track it '
                '(interpolations linear and cubic stay inside)'
                % (self.session.interpolation, len(violations),
                   100.0 * max(v.max_distance for v in violations)))
        if self.warnings.get('zmp_support') != text:
            self.get_logger().warn(text)
        self.warnings['zmp_support'] = text

    def _publish_markers_if_dirty(self) -> None:
        if self._markers_dirty:
            self.publish_markers()

    def publish_markers(self) -> None:
        """Publish footstep_markers for the last replan."""
        with self._lock:
            self._publish_markers()

    def _publish_markers(self) -> None:
        last = self.session.last
        if last is None:
            return
        self._markers_dirty = False
        s = self.session
        taken = last.steps_taken
        steps = s.steps[taken:]
        planned = np.array([[f.x, f.y, f.yaw] for f in steps]).reshape(-1, 3)
        sensed = np.array([[x, y, yaw] for _, _, x, y, yaw in s.sensed_touchdowns])
        stride = max(1, last.samples.times.size // 200)
        msg = footstep_markers(
            self.cfg['world_frame'], self._epoch_ns + last.samples.start_ns, planned,
            [f.side for f in steps], sensed.reshape(-1, 3), last.samples.zmp[::stride],
            last.samples.com[::stride], ground_z=last.samples.ground_z,
            com_z=last.samples.com_z)
        self.pub_markers.publish(msg)

    def status(self):
        """Return (level, message, values) of the current diagnostic status."""
        s = self.session
        now = self._t(self.now_ns())
        values = {
            'replans': self.replans, 'last_replan_cause': self.last_cause,
            'errors': self.errors, 'last_error': self.last_error,
            'plan_active': s.active(now),
            'steps_taken': s.last.steps_taken if s.last else 0,
            'steps_remaining': s.last.steps_remaining if s.last else 0,
            'segments': s.last.reference.segment_count if s.last else 0,
            'points': s.last.samples.offsets_ns.size if s.last else 0,
            'x0_source': s.last.x0_source if s.last else '',
            'contact_left': self.detectors['left'].in_contact,
            'contact_right': self.detectors['right'].in_contact,
            'lqr_builds': s.lqr_builds,
            'solved_replans': s.solved_replans,
            'serialization': 'cdr' if self.fast_serialization else 'objects',
            'contact_changes': self.contact_changes,
            'coalesced_replans': self.coalesced_replans,
            'deferred_replans': self.deferred_replans,
        }
        ages = s.ages(now)
        for key, name in (('com_state', 'com_state_age_s'), ('left', 'left_pose_age_s'),
                          ('right', 'right_pose_age_s')):
            values[name] = '' if ages[key] is None else '%.3f' % ages[key]
        values.update(last_latency_values(self.last_latency))
        values.update(self.latency_summary())
        warnings = list(self.warnings.values())
        stale = s.stale(now)
        if stale and s.has_plan:
            names = {'com_state': 'com_state', 'left': 'left foot pose',
                     'right': 'right foot pose'}
            warnings.append(
                'stale input (max_state_age %g s): %s; replans use the previous plan\'s '
                'predicted COM state and the planned foot placements instead'
                % (self.cfg['max_state_age'],
                   ', '.join('%s %.3f s old' % (names[k], a) for k, a in sorted(stale.items()))))
        if warnings:
            return 'WARN', '; '.join(warnings), values
        if not s.has_plan:
            return 'OK', 'waiting for a footstep plan', values
        return 'OK', ('walking' if s.active(now) else 'plan finished'), values

    def latency_summary(self) -> Dict[str, str]:
        """Return part medians and the total's p90, p99, max (ms) over the last 1000 replans."""
        return latency_summary(self.latencies)

    def _publish_diagnostics(self, level: Optional[str] = None,
                             message: Optional[str] = None) -> None:
        lvl, msg, values = self.status()
        self.pub_diag.publish(diagnostic_array(
            self.now_ns(), '%s: replanning' % self.get_name(), level or lvl, message or msg,
            values, hardware_id=self.get_fully_qualified_name()))


def main(args=None) -> None:
    """Run the planner node until Ctrl-C or shutdown."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = ZmpPlannerNode()
        executor = make_executor()
        executor.add_node(node)
        spin_until_shutdown(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is not None and node.latencies:
            node.get_logger().info('replan latency (ms): %s' % ', '.join(
                '%s %s' % kv for kv in node.latency_summary().items()))
    except (ValueError, ParameterException) as e:  # invalid parameters file
        rclpy.logging.get_logger(NODE_NAME).error('cannot start: %s' % e)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)


if __name__ == '__main__':
    main()
