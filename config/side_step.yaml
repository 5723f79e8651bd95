# Side-stepping 0.5 m to the left, written as explicit footsteps (the same
# plan as generator {distance: 0.0, lateral_distance: 0.5}): the left foot
# opens by 0.10 m, the right foot closes back to the 0.26 m stance width.
# x, y: sole centres in the world frame (m); yaw in radians (or yaw_deg).
# A step may carry touchdown_time (s after the plan start) to override the
# default timing.
name: side_step
description: 0.5 m to the left, sole centres listed explicitly
timing:
  single_support: 0.8
  double_support: 0.4
  initial_shift: 1.0
  final_settle: 1.0
initial_feet:
  left: {x: 0.0, y: 0.13, yaw: 0.0}
  right: {x: 0.0, y: -0.13, yaw: 0.0}
footsteps:
  - {side: left, x: 0.0, y: 0.23, yaw: 0.0}
  - {side: right, x: 0.0, y: -0.03, yaw: 0.0}
  - {side: left, x: 0.0, y: 0.33, yaw: 0.0}
  - {side: right, x: 0.0, y: 0.07, yaw: 0.0}
  - {side: left, x: 0.0, y: 0.43, yaw: 0.0}
  - {side: right, x: 0.0, y: 0.17, yaw: 0.0}
  - {side: left, x: 0.0, y: 0.53, yaw: 0.0}
  - {side: right, x: 0.0, y: 0.27, yaw: 0.0}
  - {side: left, x: 0.0, y: 0.63, yaw: 0.0}
  - {side: right, x: 0.0, y: 0.37, yaw: 0.0}
