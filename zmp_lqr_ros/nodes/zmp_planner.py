"""
ROS 2 node ``zmp_planner``: footstep plans and sensed contacts in, COM reference and gains out.

Subscribes (relative names): ``footsteps`` (nav_msgs/Path, reliable +
transient local), ``left_foot/pose``, ``right_foot/pose``
(geometry_msgs/PoseStamped), ``left_foot/wrench``, ``right_foot/wrench``
(geometry_msgs/WrenchStamped), ``com_state`` (nav_msgs/Odometry); sensor
topics use the sensor-data QoS (best effort, keep last), which matches
reliable and best-effort publishers alike.

Publishes ``com_reference``, ``lqr_gains``, the RViz paths and markers
(latched, :mod:`zmp_lqr_ros.nodes.planner_outputs`) and ``diagnostics``
(:mod:`zmp_lqr_ros.nodes.planner_diagnostics`).  See doc/planner_node.md for
every field.

A new plan is planned at once from the current COM state and feet (a foot
without a pose yet: its default placement; its first pose re-plans the plan
if it is elsewhere and arrives before t0, decided by the session); every
debounced contact change (touchdown or lift-off) replans from now with the
sensed feet (S1 is never re-solved; only changing com_height, gravity,
zmp_weight or input_weight builds a new ZmpLqr).  The logic lives in the
pure core: the session in :mod:`zmp_lqr_ros.replanning`, the contact
replans' queue and rate limit in :mod:`zmp_lqr_ros.contact_replans`, the
parameters in :mod:`zmp_lqr_ros.planner_parameters`, the status decisions in
:mod:`zmp_lqr_ros.planner_status`.  This node converts messages and calls
them.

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

import sys
import threading
import time
from typing import Optional

from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message

from zmp_lqr_ros.contact_replans import ContactReplans
from zmp_lqr_ros.contact_schedule import Footstep, SIDES
from zmp_lqr_ros.nodes.executors import make_executor, spin_until_shutdown
from zmp_lqr_ros.nodes.footstep_path_messages import path_pose_count, path_to_steps
from zmp_lqr_ros.nodes.parameter_descriptors import parameter_descriptor
from zmp_lqr_ros.nodes.planner_diagnostics import PlannerDiagnostics
from zmp_lqr_ros.nodes.planner_outputs import LATCHED_QOS, PlanOutputs
from zmp_lqr_ros.nodes.sensing_messages import (com_state_from_cdr, normal_force_from_cdr,
                                                pose_from_cdr)
from zmp_lqr_ros.planner_parameters import (CONSTRAINTS, has_integer_range, make_detectors,
                                            make_session, normalized, PARAMETERS, reconfigure,
                                            validate_config)
from zmp_lqr_ros.planner_statistics import LatencyRecord
from zmp_lqr_ros.planner_status import first_pose_report, missing_feet_warning, support_warning
from zmp_lqr_ros.sensed_state import FirstPose
from zmp_lqr_ros.support_violations import support_polygon_violations
from zmp_lqr_ros.trajectory_samples import Replan

NODE_NAME = 'zmp_planner'


class ZmpPlannerNode(Node):
    """The planner node (see the module docstring)."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs):
        """Declare parameters, build the session, create topics and timers."""
        super().__init__(node_name, **kwargs)
        for name, (default, description, rng) in PARAMETERS.items():
            lo, hi = rng or (None, None)
            self.declare_parameter(name, default, parameter_descriptor(
                description, lo, hi, integer=has_integer_range(name),
                constraints=CONSTRAINTS.get(name, ''), double_array=isinstance(default, list)))
        self.cfg = {name: normalized(name, self.get_parameter(name).value)
                    for name in PARAMETERS}
        validate_config(self.cfg)  # an invalid params file stops the node here
        self.session = make_session(self.cfg)
        self.detectors = make_detectors(self.cfg)
        self.outputs = PlanOutputs(self)
        self.diagnostics = PlannerDiagnostics(self)
        self._epoch_ns: Optional[int] = None
        self.replans = 0
        self.wrench_count = 0
        self.last_cause = ''
        self.latency = LatencyRecord()   # per replan
        self.contact_replans = ContactReplans()
        self.path_seconds = 0.0
        # per thread: the CPU time at the input that started a replan (wall - CPU = waiting)
        self._replan_clock = threading.local()
        self._lock = threading.Lock()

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
                                             self.diagnostics.publish)
        self._marker_timer = self.create_timer(self.cfg['markers_period'],
                                               self._publish_markers_if_due)
        self._replan_timer = self.create_timer(self.cfg['min_replan_interval'],
                                               self._replan_deferred)
        self.get_logger().info(
            'zmp_planner ready: com_height %.3f m, sample_period %.3f s, %s ZMP, %s'
            % (self.cfg['com_height'], self.cfg['sample_period'], self.cfg['interpolation'],
               'CDR fast path' if self.outputs.fast_serialization else 'message objects'))

    # the counts that the diagnostics report and the benchmarks read

    last_latency = property(lambda self: self.latency.last)
    contact_changes = property(lambda self: self.contact_replans.contact_changes)
    coalesced_replans = property(lambda self: self.contact_replans.coalesced_replans)
    deferred_replans = property(lambda self: self.contact_replans.deferred_replans)

    # ------------------------------------------------------------- helpers

    def now_ns(self) -> int:
        """Return the node clock's time in ns (simulated time with use_sim_time)."""
        return self.get_clock().now().nanoseconds

    def session_time(self, ns: int) -> float:
        """Seconds on the session's time axis (relative to the node's epoch)."""
        if self._epoch_ns is None:
            self._epoch_ns = int(ns)
        return (int(ns) - self._epoch_ns) * 1e-9

    def _ns(self, t: float) -> int:
        return self._epoch_ns + int(round(t * 1e9))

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
            self.diagnostics.error('rejected footstep plan', e)
            return
        self._on_footsteps(msg, received)

    def _on_footsteps(self, msg: Path, received: Optional[float] = None) -> None:
        received = self._start_clock() if received is None else received
        with self._lock:
            replan = self._new_plan(msg, received)
        if replan is not None:
            self._check_support(replan)   # outside the lock: not on any latency path
            self.diagnostics.publish()

    def _new_plan(self, msg: Path, received: float) -> Optional[Replan]:
        now_ns = self.now_ns()
        self._apply_contact_events(self.session_time(now_ns))  # contact states for the plan
        try:
            decoded = path_to_steps(msg, self.cfg['world_frame'],
                                    self.cfg['left_foot_frame'],
                                    self.cfg['right_foot_frame'],
                                    int(self.cfg['max_steps']))
            steps = [Footstep(side, p[0], p[1], p[3])
                     for side, p in zip(decoded.sides, decoded.poses)]
            t0_ns = decoded.t0_ns or now_ns
            now = self.session_time(now_ns)
            touchdown = [self.session_time(ns) if ns else None for ns in decoded.touchdown_ns]
            self.diagnostics.warn('feet', missing_feet_warning(self.session.unsensed_feet))
            replan = self.session.set_plan(steps, self.session_time(t0_ns), now, touchdown)
        except ValueError as e:
            self.diagnostics.error('rejected footstep plan', e)
            return None  # a pending contact replan of the old plan stays pending
        self.contact_replans.covered()
        self.get_logger().info('new footstep plan: %d steps, start %.3f s, %d points'
                               % (len(steps), t0_ns * 1e-9, replan.samples.offsets_ns.size))
        self._publish(replan, received)
        return replan

    def _stamp_ns(self, stamp_ns: int) -> float:
        """Session time of a stamp in ns (zero means now)."""
        return self.session_time(stamp_ns or self.now_ns())

    # sensor group: parse, validate, store (single assignments), detect contacts

    def _on_pose(self, side: str, data: bytes) -> None:
        try:
            stamp_ns, pose = pose_from_cdr(data, self.cfg['world_frame'], '%s_foot/pose' % side)
            stamp = self._stamp_ns(stamp_ns)
            if side not in self.session.default_placed_feet:
                # a store (no lock): a plan set meanwhile from this foot's default placement
                # sees this pose or the next one
                self.session.update_foot_pose(side, *pose, stamp)
                return
            received = self._start_clock()
            with self._lock:
                first = self._first_pose(side, pose, stamp, received)
        except ValueError as e:
            self.diagnostics.error('ignored %s foot pose' % side, e)
            return
        if first is not None and first.replan is not None:
            self._check_support(first.replan)   # outside the lock, as for a new plan
            self.diagnostics.publish()

    def _first_pose(self, side: str, pose, stamp: float, received: float) -> Optional[FirstPose]:
        """Record the first pose of a foot the plan placed by default; publish a re-plan."""
        now = self.session_time(self.now_ns())
        self._apply_contact_events(now)  # contact states for a re-plan
        first = self.session.update_foot_pose(side, *pose, stamp, now=now)
        if first is None:
            return None   # a new plan came first: this foot is not placed by default any more
        # the standing warning names the feet still unsensed (not logged again: no news)
        self.diagnostics.warnings.update('feet', missing_feet_warning(self.session.unsensed_feet))
        level, text = first_pose_report(first, self.session.unsensed_feet)
        if level == 'ERROR':
            self.diagnostics.error(text, ValueError(first.error))
        elif level == 'WARN':
            self.get_logger().warn(text)
        elif text:
            self.get_logger().info(text)
        if first.replan is not None:
            self.contact_replans.covered()
            self._publish(first.replan, received)
        return first

    def _on_com_state(self, data: bytes) -> None:
        try:
            stamp_ns, x0, z = com_state_from_cdr(data, self.cfg['world_frame'])
            self.session.update_com_state(x0, z, self._stamp_ns(stamp_ns))
        except ValueError as e:
            self.diagnostics.error('ignored com_state', e)

    def _on_wrench(self, side: str, data: bytes) -> None:
        received = self._start_clock()
        self.wrench_count += 1
        try:
            stamp_ns, force, _ = normal_force_from_cdr(data, '%s_foot/wrench' % side)
        except ValueError as e:
            self.diagnostics.error('ignored %s foot wrench' % side, e)
            return
        if not self.contact_replans.force_sample(self.session, side, self.detectors[side],
                                                 force, self._stamp_ns(stamp_ns)):
            return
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
        self.contact_replans.apply(self.session, now, self.cfg['replan_on_contact'])

    def _replan_on_contacts(self, received: Optional[float]) -> None:
        """Apply queued changes; replan once for all of them if the rate limit allows."""
        now = self.session_time(self.now_ns())
        # None while the rate limit holds: the deferred-replan timer replans at its end
        cause = self.contact_replans.take(self.session, now, self.cfg['replan_on_contact'],
                                          self.cfg['min_replan_interval'])
        if cause is None:
            return
        try:
            replan = self.session.replan(now, cause)
        except ValueError as e:
            self.diagnostics.error('replan after %s failed' % cause, e)
            return
        self._publish(replan, time.perf_counter() if received is None else received,
                      record_latency=received is not None)

    def _replan_deferred(self) -> None:
        """Timer (planning group): replan the changes that the rate limit held back."""
        if self.contact_replans.idle:
            return
        with self._lock:
            before = self.replans
            self._replan_on_contacts(None)
            self.contact_replans.deferred_replans += self.replans - before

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
            self.diagnostics.error('rejected parameter update', e)
            return SetParametersResult(successful=False, reason=reason)
        if replan is not None:
            self._check_support(replan)   # after publishing, outside the lock
        return SetParametersResult(successful=True)

    def _apply(self, cfg, changed) -> Optional[Replan]:
        """Apply a validated configuration (ValueError leaves everything unchanged)."""
        replan_needed = reconfigure(self.session, self.detectors, cfg, changed)
        self.cfg = cfg
        for name, timer, callback in (
                ('diagnostics_period', '_diag_timer', self.diagnostics.publish),
                ('markers_period', '_marker_timer', self._publish_markers_if_due),
                ('min_replan_interval', '_replan_timer', self._replan_deferred)):
            if name in changed:
                getattr(self, timer).cancel()
                setattr(self, timer, self.create_timer(cfg[name], callback))
        s = self.session
        if replan_needed and s.has_plan:
            now = self.session_time(self.now_ns())
            self._apply_contact_events(now)
            if s.active(now):
                received = self._start_clock()
                try:
                    replan = s.replan(now, 'parameters: ' + ', '.join(sorted(changed)))
                except ValueError as e:
                    self.diagnostics.error('replan after parameter change failed', e)
                    return None
                self.contact_replans.covered()
                self._publish(replan, received)
                return replan
        return None

    # ------------------------------------------------------------ publishing

    def _start_clock(self) -> float:
        """Start timing a possible replan in this thread: return the wall clock (s)."""
        wall = time.perf_counter()
        self._replan_clock.cpu = time.thread_time()   # read inside the wall interval
        return wall

    def _publish(self, replan: Replan, received: float, record_latency: bool = True) -> None:
        """Publish com_reference and lqr_gains of a replan (record the latency), then paths."""
        latency, self.path_seconds = self.outputs.publish_replan(
            replan, self._epoch_ns, self.cfg['world_frame'], received,
            getattr(self._replan_clock, 'cpu', None))
        self.replans += 1
        self.last_cause = replan.cause
        if record_latency:  # a deferred replan's wait is the rate limit's, not a latency
            self.latency.add(latency)
        # after a solved plan: the placement responses that later replans restart from
        if not self.session.prepare_responses() and self.session.responses_error:
            self.diagnostics.error('placement responses (replans keep solving)',
                                   ValueError(self.session.responses_error))

    def _check_support(self, replan: Replan) -> None:
        """Warn while the plan's ZMP reference leaves the support polygon (cubic overshoot)."""
        self.diagnostics.warn('zmp_support', support_warning(
            self.session.interpolation, support_polygon_violations(replan.reference)))

    def _publish_markers_if_due(self) -> None:
        """Timer: publish footstep_markers if a replan came since the last ones."""
        if self.outputs.markers_due:
            with self._lock:
                self.outputs.publish_markers(self.session, self.cfg['world_frame'],
                                             self._epoch_ns)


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
        if node is not None and node.latency.records:
            node.get_logger().info('replan latency (ms): %s' % ', '.join(
                '%s %s' % kv for kv in node.latency.summary().items()))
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
