"""
ROS 2 node ``pelvis_tf_broadcaster``: the world -> pelvis transform for RViz.

robot_state_publisher turns ``joint_states`` into the transforms between the
robot's links, but it cannot know where the floating pelvis is in the world.
This node subscribes to the bridge's ``pelvis/pose`` (geometry_msgs/PoseStamped
in ``world_frame``) and broadcasts, on /tf, the transform ``world_frame`` ->
``pelvis_frame`` (the URDF's root link) with the pose's stamp. A pose with NaN
or inf, a zero quaternion or another frame is logged as an ERROR and skipped
(the last transform stays the latest on /tf).

tf2_ros is imported lazily: it belongs to every ROS 2 install but has no PyPI
wheel, so on a PyPI-only machine the node logs one ERROR saying so and exits
with code 1. Nothing else needs the transform: the planner, the bridge and the
demo never read /tf.
"""

import sys

from geometry_msgs.msg import PoseStamped, TransformStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from zmp_lqr_ros.nodes.sensing_messages import pose_from_msg

PARAMETERS = {
    'world_frame': ('world', 'frame of the pelvis pose, parent of the broadcast transform'),
    'pelvis_frame': ('pelvis', 'child frame of the broadcast transform (the URDF root link)'),
}

TF2_MISSING = ('tf2_ros cannot be imported ({reason}): the world -> pelvis transform needs '
               'it. It comes with a ROS 2 install (apt install ros-jazzy-tf2-ros, then source '
               '/opt/ros/jazzy/setup.bash) and has no PyPI wheel; without it RViz shows the '
               'markers and topics but not the robot model in the world frame.')


def transform_from_pose(msg: PoseStamped, world_frame: str, pelvis_frame: str
                        ) -> TransformStamped:
    """Return the transform world_frame -> pelvis_frame of a pose; ValueError if it is bad."""
    pose_from_msg(msg, world_frame, 'pelvis/pose')     # NaN, zero quaternion, frame
    t = TransformStamped()
    t.header.stamp = msg.header.stamp
    t.header.frame_id = world_frame
    t.child_frame_id = pelvis_frame
    p, q = msg.pose.position, msg.pose.orientation
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (
        p.x, p.y, p.z)
    norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) ** 0.5
    r = t.transform.rotation
    r.x, r.y, r.z, r.w = q.x / norm, q.y / norm, q.z / norm, q.w / norm
    return t


class PelvisTfBroadcaster(Node):
    """Broadcast world -> pelvis from ``pelvis/pose`` (see the module docstring)."""

    def __init__(self, broadcaster_type, **kwargs):
        """Declare parameters; ``broadcaster_type`` is tf2_ros.TransformBroadcaster."""
        super().__init__('pelvis_tf_broadcaster', **kwargs)
        for name, (default, description) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, additional_constraints='non-empty'))
            if not self.get_parameter(name).value:
                raise ValueError(f'{name} must be a non-empty frame id')
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.broadcaster = broadcaster_type(self)
        self.sent = 0
        self.errors = 0
        self.create_subscription(PoseStamped, 'pelvis/pose', self._on_pose,
                                 qos_profile_sensor_data)

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name in PARAMETERS and not (isinstance(p.value, str) and p.value):
                reason = f'{p.name} must be a non-empty frame id, got {p.value!r}'
                self.get_logger().error(f'rejected parameter update: {reason}')
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _on_pose(self, msg: PoseStamped) -> None:
        world = self.get_parameter('world_frame').value
        try:
            t = transform_from_pose(msg, world, self.get_parameter('pelvis_frame').value)
        except ValueError as err:
            self.errors += 1
            self.get_logger().error(f'ignored pelvis pose: {err}', throttle_duration_sec=1.0)
            return
        self.broadcaster.sendTransform(t)
        self.sent += 1


def main(args=None) -> int:
    """Run the broadcaster; exit code 1 when tf2_ros is missing or a parameter is invalid."""
    rclpy.init(args=args)
    node = None
    code = 0
    logger = rclpy.logging.get_logger('pelvis_tf_broadcaster')
    try:
        try:
            from tf2_ros import TransformBroadcaster
        except ImportError as err:
            logger.error(TF2_MISSING.format(reason=err))
            return 1
        node = PelvisTfBroadcaster(TransformBroadcaster)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as err:
        logger.error(f'cannot start: {err}')
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
