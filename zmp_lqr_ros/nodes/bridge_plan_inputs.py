"""
The ``atlas_bridge`` node's plan subscriptions: com_reference, lqr_gains and footsteps.

:class:`PlanSubscriptions` subscribes (reliable, transient local, depth 1),
checks and decodes each message in the executor thread and hands it to the
bridge's :class:`~zmp_lqr_ros.bridge_plans.PlanInbox`; a bad message is
rejected through the bridge (logged, an ERROR diagnostic) and the last valid
plan and schedule stay in force.
"""

from typing import Callable, Dict

from nav_msgs.msg import Path
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from zmp_lqr_ros.bridge_plans import lifted_feet_refusal, path_footsteps, PlanInbox
from zmp_lqr_ros.contact_detection import ContactDetector
from zmp_lqr_ros.nodes.footstep_path_messages import path_to_steps
from zmp_lqr_ros.nodes.plan_messages import com_reference_from_msg, lqr_gains_from_msg
from zmp_lqr_ros.trajectory_interpolation import MessagePlan


class PlanSubscriptions:
    """
    The bridge's three plan subscriptions, feeding ``inbox``.

    ``value(name)`` reads a bridge parameter, ``reject(what, error)`` reports
    a bad message, ``sim_ns()`` is the simulated time (ns) and ``contacts``
    are the bridge's contact detectors (a new footstep list needs both feet
    down while walking).
    """

    def __init__(self, node, inbox: PlanInbox, qos, value: Callable[[str], object],
                 reject: Callable[[str, Exception], None], sim_ns: Callable[[], int],
                 contacts: Dict[str, ContactDetector]) -> None:
        """Create the subscriptions on ``node``."""
        self.node, self.inbox, self._value, self._reject = node, inbox, value, reject
        self._sim_ns, self._contacts = sim_ns, contacts
        node.create_subscription(MultiDOFJointTrajectory, 'com_reference', self.on_reference,
                                 qos)
        node.create_subscription(JointTrajectory, 'lqr_gains', self.on_gains, qos)
        node.create_subscription(Path, 'footsteps', self.on_footsteps, qos)

    def on_reference(self, msg) -> None:
        """Check and keep a com_reference (in the world frame, at least 2 points)."""
        world = self._value('world_frame')
        try:
            if msg.header.frame_id != world:
                raise ValueError(f'frame_id {msg.header.frame_id!r} is not the world frame '
                                 f'{world!r}')
            ref = com_reference_from_msg(msg)
            if len(ref['offsets_ns']) < 2:
                raise ValueError('needs at least 2 points')
        except (ValueError, IndexError, AttributeError) as err:
            self._reject('com_reference', err)
            return
        self._accept(self.inbox.add_reference(ref))

    def on_gains(self, msg) -> None:
        """Check and keep an lqr_gains."""
        try:
            gains = lqr_gains_from_msg(msg)
        except (ValueError, IndexError, AttributeError) as err:
            self._reject('lqr_gains', err)
            return
        self._accept(self.inbox.add_gains(gains))

    def _accept(self, pair) -> None:
        """Make a plan of a (com_reference, lqr_gains) pair of one stamp, if there is one."""
        if pair is None:
            return
        try:
            plan = MessagePlan(*pair, self._value('feedback_gain_scale'))
        except ValueError as err:
            self._reject('plan (com_reference + lqr_gains)', err)
            return
        # a late or re-delivered older plan (e.g. transient-local history after a DDS
        # rematch): the newer one stays in force
        current = self.inbox.accept(plan)
        if current is not None:
            self.node.get_logger().warning(
                f'ignored a plan stamped {plan.stamp_ns * 1e-9:.3f} s, older than the one in '
                f'force ({current.stamp_ns * 1e-9:.3f} s)')

    def on_footsteps(self, msg) -> None:
        """Check and keep a footstep list until it can start (refused with a foot lifted)."""
        try:
            steps = path_to_steps(msg, self._value('world_frame'),
                                  self._value('left_foot_frame'),
                                  self._value('right_foot_frame'), self._value('max_steps'))
            path_footsteps(steps)       # checks the sides and numbers
        except (ValueError, IndexError, AttributeError) as err:
            self._reject('footsteps', err)
            return
        sim_ns = self._sim_ns()
        refusal = lifted_feet_refusal(self._contacts, self.inbox.plan, sim_ns * 1e-9)
        if refusal is not None:
            self._reject('footsteps', ValueError(refusal))
            return
        self.inbox.add_steps(steps, sim_ns)
