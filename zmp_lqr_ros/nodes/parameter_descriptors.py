"""
The ROS parameter descriptors of the nodes' parameter tables (ranges enforced by rclpy).

``zmp_planner`` and ``atlas_bridge`` keep their parameters in pure tables
(:mod:`zmp_lqr_ros.planner_parameters`, :mod:`zmp_lqr_ros.bridge_parameters`);
:func:`parameter_descriptor` turns one row into the descriptor it is declared
with, so that ``ros2 param describe`` shows the range and constraints.
"""

from typing import Optional

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)


def parameter_descriptor(description: str, lo: Optional[float] = None,
                         hi: Optional[float] = None, integer: bool = False,
                         read_only: bool = False, constraints: str = '',
                         double_array: bool = False) -> ParameterDescriptor:
    """Return the descriptor of one parameter: its range [lo, hi] if lo is given."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                     additional_constraints=constraints)
    if lo is not None:
        if integer:
            descriptor.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi),
                                                     step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(lo), to_value=float(hi), step=0.0)]
    if double_array:
        descriptor.type = ParameterType.PARAMETER_DOUBLE_ARRAY
    return descriptor
