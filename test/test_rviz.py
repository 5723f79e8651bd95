"""
rviz/walk.rviz: a valid RViz2 config whose every topic is published, with that type, by the nodes.

The topics are checked over DDS: the bridge (with the PyBullet robot) and the
planner run in-process, and a probe reads the ROS graph (names, types and the
publishers' QoS, which must satisfy what each display asks for).
"""

from pathlib import Path
import time
import xml.etree.ElementTree as ET

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from std_msgs.msg import String
import yaml

from zmp_lqr_ros import resources
from zmp_lqr_ros.nodes.zmp_planner import LATCHED_QOS

ROOT = Path(__file__).resolve().parent.parent
RVIZ = ROOT / 'rviz' / 'walk.rviz'

# the message type each RViz2 display subscribes to (rviz_default_plugins)
DISPLAY_TYPES = {
    'rviz_default_plugins/RobotModel': 'std_msgs/msg/String',
    'rviz_default_plugins/MarkerArray': 'visualization_msgs/msg/MarkerArray',
    'rviz_default_plugins/Odometry': 'nav_msgs/msg/Odometry',
    'rviz_default_plugins/Pose': 'geometry_msgs/msg/PoseStamped',
    'rviz_default_plugins/Path': 'nav_msgs/msg/Path',
}
TOPICLESS = {'rviz_default_plugins/Grid', 'rviz_default_plugins/TF'}


def _config() -> dict:
    return yaml.safe_load(RVIZ.read_text())


def _displayed_topics():
    """Return (display name, topic, type, durability, reliability) of every topic display."""
    result = []
    for d in _config()['Visualization Manager']['Displays']:
        if d['Class'] in TOPICLESS:
            continue
        topic = d['Description Topic'] if d['Class'].endswith('/RobotModel') else d['Topic']
        result.append((d['Name'], topic['Value'], DISPLAY_TYPES[d['Class']],
                       topic.get('Durability Policy', 'Volatile'),
                       topic.get('Reliability Policy', 'Reliable')))
    return result


def test_config_has_the_rviz2_structure():
    config = _config()
    assert {'Panels', 'Visualization Manager', 'Window Geometry'} <= set(config)
    assert all(p['Class'].startswith('rviz_common/') for p in config['Panels'])
    manager = config['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'world'
    assert manager['Views']['Current']['Class'].startswith('rviz_default_plugins/')
    classes = [d['Class'] for d in manager['Displays']]
    assert [c for c in classes if c not in DISPLAY_TYPES and c not in TOPICLESS] == []
    for d in manager['Displays']:
        assert d['Name'] and isinstance(d['Enabled'], bool)
    robot = next(d for d in manager['Displays'] if d['Class'].endswith('/RobotModel'))
    assert robot['Description Source'] == 'Topic'
    topics = {t[1] for t in _displayed_topics()}
    assert {'/robot_description', '/footstep_markers', '/com_reference_path',
            '/zmp_reference_path', '/com_state', '/pelvis/pose', '/left_foot/pose',
            '/right_foot/pose'} <= topics


@pytest.fixture(scope='module')
def graph():
    """Bridge (PyBullet robot) and planner in-process; a probe that reads the graph."""
    from zmp_lqr_ros.nodes.atlas_bridge import AtlasBridge
    from zmp_lqr_ros.nodes.zmp_planner import ZmpPlannerNode
    context = rclpy.Context()
    rclpy.init(context=context)
    bridge = AtlasBridge(context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=False)])
    planner = ZmpPlannerNode(context=context)
    probe = rclpy.create_node('rviz_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    for node in (bridge, planner, probe):
        executor.add_node(node)
    yield bridge, probe, executor
    executor.shutdown(timeout_sec=1.0)
    bridge.backend.close()
    for node in (bridge, planner, probe):
        node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_every_displayed_topic_is_published_with_its_type_and_qos(graph):
    bridge, probe, executor = graph
    wanted = _displayed_topics()
    deadline = time.monotonic() + 20.0
    while True:
        published = dict(probe.get_topic_names_and_types())
        missing = [(topic, kind) for _, topic, kind, _, _ in wanted
                   if kind not in published.get(topic, [])]
        if not missing or time.monotonic() > deadline:
            break
        executor.spin_once(timeout_sec=0.05)
    assert missing == [], f'displayed in walk.rviz but not published: {missing}'
    for name, topic, kind, durability, reliability in wanted:
        ours = [e for e in probe.get_publishers_info_by_topic(topic)
                if e.node_name in ('atlas_bridge', 'zmp_planner')]
        assert ours, f'{name}: {topic} has no publisher among the nodes'
        for endpoint in ours:
            qos = endpoint.qos_profile
            if durability == 'Transient Local':      # the display asks for latched data
                assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL, (name, topic)
            if reliability == 'Reliable':
                assert qos.reliability == ReliabilityPolicy.RELIABLE, (name, topic)


def test_robot_description_is_the_simulated_urdf_and_names_the_joint_states(graph):
    bridge, probe, executor = graph
    received = []
    sub = probe.create_subscription(String, 'robot_description', received.append, LATCHED_QOS)
    deadline = time.monotonic() + 20.0
    while not received and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    probe.destroy_subscription(sub)
    assert received, 'no latched robot_description received'
    text = received[0].data
    assert text == resources.urdf_path().read_text()
    urdf = ET.fromstring(text)
    joints = {j.get('name'): j for j in urdf.iter('joint')}
    children = {j.find('child').get('link') for j in joints.values()}
    roots = [link.get('name') for link in urdf.iter('link') if link.get('name') not in children]
    assert roots == ['pelvis']          # the frame pelvis_tf_broadcaster places in the world
    # robot_state_publisher can place every link only if joint_states names its joints
    for name in bridge.backend.joint_names:
        assert name in joints and joints[name].get('type') != 'fixed', name
