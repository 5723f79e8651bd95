"""The footstep_publisher node over real rclpy / DDS: its subscriptions once the plan is out."""

from rclpy.parameter import Parameter

import ros_fixtures as rf
from zmp_lqr_ros.nodes.footstep_publisher import FootstepPublisherNode, plan_to_path
from zmp_lqr_ros.nodes.stamps_and_quaternions import time_to_ns
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.resources import config_path

ros_context = rf.ros_context


def _clock_subscriptions(node) -> int:
    return sum(1 for sub in node.subscriptions if sub.topic_name == '/clock')


def test_the_publisher_drops_its_clock_subscription_once_the_plan_is_stamped(ros_context):
    """
    It subscribes to /clock until the first clock message stamps the plan, then not.

    A node that kept use_sim_time on would keep the subscription (1 after the plan)
    and wake for every /clock message of the walk: the check fails for it.
    """
    plan = load_plan(config_path('paper_walk.yaml'))
    h = rf.Harness(ros_context)
    got = []
    h.robot.create_subscription(type(plan_to_path(plan, 1)), 'footsteps', got.append,
                                rf.LATCHED_QOS)
    pub = FootstepPublisherNode(context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('start_delay', value=1.0)])
    h.executor.add_node(pub)
    try:
        assert pub.published is None and _clock_subscriptions(pub) == 1
        h.spin_until(lambda: got, repeat=lambda: h.robot.publish_clock(5 * rf.NS))
        assert time_to_ns(got[-1].header.stamp) == 6 * rf.NS
        assert _clock_subscriptions(pub) == 0
        assert pub.get_parameter('use_sim_time').value is False
        # the plan stays latched for a late subscriber
        late = []
        h.robot.create_subscription(type(got[-1]), 'footsteps', late.append, rf.LATCHED_QOS)
        h.spin_until(lambda: late)
        assert late[-1].header.stamp == got[-1].header.stamp
    finally:
        h.executor.remove_node(pub)
        pub.destroy_node()
        h.close()
