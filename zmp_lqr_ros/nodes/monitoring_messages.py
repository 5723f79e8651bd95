"""Messages for watching a walk: RViz markers of the plan and one-status diagnostics."""

from typing import Dict, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Vector3
import numpy as np
from visualization_msgs.msg import Marker, MarkerArray

from zmp_lqr_ros.nodes.stamps_and_quaternions import ns_to_time, quaternion_from_yaw
from zmp_lqr_ros.robot.model import SOLE_LENGTH, SOLE_WIDTH


def _color(r: float, g: float, b: float, a: float = 1.0):
    from std_msgs.msg import ColorRGBA
    return ColorRGBA(r=r, g=g, b=b, a=a)


def footstep_markers(frame_id: str, stamp_ns: int, planned: np.ndarray,
                     planned_sides: Sequence[str], sensed: np.ndarray,
                     zmp_path: np.ndarray, com_path: np.ndarray,
                     sole: Tuple[float, float] = (SOLE_LENGTH, SOLE_WIDTH),
                     ground_z: float = 0.0, com_z: float = 1.0) -> MarkerArray:
    """
    Build RViz markers: planned (left green, right red), sensed (grey) soles, ZMP, COM.

    planned/sensed (n, 3): x, y, yaw; zmp_path/com_path (m, 2).  The first
    marker is a DELETEALL, so steps that dropped out disappear.
    """
    stamp = ns_to_time(stamp_ns)
    out = [Marker(action=Marker.DELETEALL)]

    def base(ns: str, mid: int, mtype: int) -> Marker:
        mk = Marker()
        mk.header.frame_id = frame_id
        mk.header.stamp = stamp
        mk.ns = ns
        mk.id = mid
        mk.type = mtype
        mk.action = Marker.ADD
        mk.pose.orientation.w = 1.0
        return mk

    for ns, rows, sides in (('planned_footsteps', planned, planned_sides),
                            ('sensed_footsteps', sensed, None)):
        for i, row in enumerate(np.asarray(rows, dtype=float).reshape(-1, 3)):
            mk = base(ns, i, Marker.CUBE)
            mk.pose.position = Point(x=float(row[0]), y=float(row[1]), z=ground_z + 0.005)
            mk.pose.orientation = quaternion_from_yaw(float(row[2]))
            mk.scale = Vector3(x=sole[0], y=sole[1], z=0.01)
            if sides is None:
                mk.color = _color(0.6, 0.6, 0.6, 0.6)
            elif sides[i] == 'left':
                mk.color = _color(0.1, 0.7, 0.2, 0.5)
            else:
                mk.color = _color(0.8, 0.2, 0.1, 0.5)
            out.append(mk)
    for ns, mid, path, z, color in (('zmp', 0, zmp_path, ground_z + 0.01, (0.1, 0.3, 1.0)),
                                    ('com', 0, com_path, com_z, (1.0, 0.6, 0.0))):
        mk = base(ns, mid, Marker.LINE_STRIP)
        mk.scale.x = 0.01
        mk.color = _color(*color)
        mk.points = [Point(x=x, y=y, z=z) for x, y in np.asarray(path).tolist()]
        out.append(mk)
    return MarkerArray(markers=out)


_LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
           'ERROR': DiagnosticStatus.ERROR, 'STALE': DiagnosticStatus.STALE}


def diagnostic_array(stamp_ns: int, name: str, level: str, message: str,
                     values: Dict[str, object], hardware_id: str = '') -> DiagnosticArray:
    """One-status DiagnosticArray; level is 'OK', 'WARN', 'ERROR' or 'STALE'."""
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_time(stamp_ns)
    status = DiagnosticStatus()
    status.level = _LEVELS[level]
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    msg.status = [status]
    return msg


def diagnostic_level_name(level) -> str:
    """Return 'OK'/'WARN'/'ERROR'/'STALE' for a DiagnosticStatus level byte."""
    for k, v in _LEVELS.items():
        if v == level:
            return k
    return repr(level)
