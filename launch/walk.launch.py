"""
Launch the closed-loop walk: atlas_bridge, zmp_planner and footstep_publisher.

For a full ROS 2 Jazzy install (after ``colcon build``)::

    ros2 launch zmp_lqr_ros walk.launch.py
    ros2 launch zmp_lqr_ros walk.launch.py plan_file:=/path/plan.yaml gui:=true \
        foot_tracking_gain_scale:=0.1 replan_on_contact:=false push_force:=150.0
    ros2 launch zmp_lqr_ros walk.launch.py rviz:=true

The same three nodes with the same parameter files as ``zmp-lqr-demo``
(which starts them as processes on machines without ``ros2 launch``); all
nodes but the bridge run on the simulated time the bridge publishes on
``/clock``. Nothing is recorded here: use ``zmp-lqr-demo`` for the outputs.

``rviz:=true`` adds RViz with ``rviz/walk.rviz``, robot_state_publisher (the
link transforms from ``joint_states`` and the URDF) and pelvis_tf_broadcaster
(world -> pelvis from ``pelvis/pose``; it needs tf2_ros and exits with an
error without it).

The plan file's own step timing (``timing:`` in its YAML) reaches the planner
and the bridge as their ``*_duration`` parameters, as ``zmp-lqr-demo`` passes
it (``plan_files.plan_timing_parameters``): the footstep Path carries only
the touchdown times, and the nodes build the lift-offs from these. The plan
file is therefore read when the launch runs (an ``OpaqueFunction``).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from zmp_lqr_ros.nodes.footstep_publisher import resolve_plan_file
from zmp_lqr_ros.plan_files import load_plan, plan_timing_parameters

PACKAGE = 'zmp_lqr_ros'


def generate_launch_description():
    """Return the launch description of the walk."""
    share = get_package_share_directory(PACKAGE)
    config = os.path.join(share, 'config')
    args = {
        'plan_file': os.path.join(config, 'paper_walk.yaml'),
        'gui': 'false',
        'real_time_factor': '1.0',
        'foot_tracking_gain_scale': '1.0',
        'feedback_gain_scale': '1.0',
        'replan_on_contact': 'true',
        'push_force': '0.0',
        'push_time': '-1.0',
        'rviz': 'false',
        # > 0: the planner under 'chrt -f N' (SCHED_FIFO; needs CAP_SYS_NICE or ulimit -r)
        'planner_priority': '0',
    }
    declared = [DeclareLaunchArgument(name, default_value=value) for name, value in args.items()]

    def arg(name, value_type):
        return ParameterValue(LaunchConfiguration(name), value_type=value_type)

    def walk_nodes(context):
        """Return the three nodes, with the step timing of the plan file given at launch."""
        plan_file = resolve_plan_file(LaunchConfiguration('plan_file').perform(context))
        timing = plan_timing_parameters(load_plan(plan_file))
        priority = int(LaunchConfiguration('planner_priority').perform(context))
        return _walk_nodes(config, arg, plan_file, timing, priority)

    with_rviz = IfCondition(LaunchConfiguration('rviz'))
    with open(os.path.join(share, 'urdf', 'atlas_like.urdf')) as f:
        urdf = f.read()
    robot_state_publisher = Node(
        package='robot_state_publisher', executable='robot_state_publisher',
        name='robot_state_publisher', output='screen', condition=with_rviz,
        parameters=[{'robot_description': urdf, 'use_sim_time': True}])
    pelvis_tf = Node(
        package=PACKAGE, executable='pelvis_tf_broadcaster', name='pelvis_tf_broadcaster',
        output='screen', condition=with_rviz, parameters=[{'use_sim_time': True}])
    rviz = Node(
        package='rviz2', executable='rviz2', name='rviz2', output='screen',
        condition=with_rviz, arguments=['-d', os.path.join(share, 'rviz', 'walk.rviz')],
        parameters=[{'use_sim_time': True}])
    return LaunchDescription(declared + [OpaqueFunction(function=walk_nodes),
                                         robot_state_publisher, pelvis_tf, rviz])


def _walk_nodes(config, arg, plan_file, timing, planner_priority=0):
    """Return atlas_bridge, zmp_planner and footstep_publisher; timing: the plan's."""
    bridge = Node(
        package=PACKAGE, executable='atlas_bridge', name='atlas_bridge', output='screen',
        parameters=[os.path.join(config, 'atlas_bridge.yaml'), {
            'use_sim_time': False,
            # as zmp-lqr-demo: sim time held until the planner subscribes and the first plan
            # arrives, so the walk starts from the standing robot however slow start-up is
            'wait_for_plan': True,
            'wait_for_subscribers': 1,
            'gui': arg('gui', bool),
            'real_time_factor': arg('real_time_factor', float),
            'foot_tracking_gain_scale': arg('foot_tracking_gain_scale', float),
            'feedback_gain_scale': arg('feedback_gain_scale', float),
            'wait_for_replan': arg('replan_on_contact', bool),
            'push_force': arg('push_force', float),
            'push_time': arg('push_time', float),
            **timing,
        }])
    # doc/demo.md#scheduling-the-planner: SCHED_FIFO keeps the replans off the other loads
    realtime = {'prefix': 'chrt -f %d' % planner_priority} if planner_priority > 0 else {}
    planner = Node(
        package=PACKAGE, executable='zmp_planner', name='zmp_planner', output='screen',
        **realtime, parameters=[os.path.join(config, 'planner.yaml'), {
            'use_sim_time': True,
            'replan_on_contact': arg('replan_on_contact', bool),
            **timing,
        }])
    publisher = Node(
        package=PACKAGE, executable='footstep_publisher', name='footstep_publisher',
        output='screen',
        parameters=[os.path.join(config, 'footstep_publisher.yaml'), {
            'use_sim_time': True,
            'plan_file': plan_file,
        }])
    return [bridge, planner, publisher]
