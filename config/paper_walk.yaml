# The paper's scenario (Tedrake et al., Sec. IV): 16 footsteps, Atlas walks
# 2 m forward and turns 90 degrees to the left.
# Generated: 8 forward steps of 0.25 m, then 8 steps turning in place
# (4 openings of 22.5 degrees, the last step brings the feet side by side).
# Final stance midpoint (2.0, 0.0), heading 90 degrees. 34 linear ZMP segments.
name: paper_walk
description: 16 footsteps, 2 m forward, 90 degree turn left
timing:
  single_support: 0.8
  double_support: 0.4
  initial_shift: 1.0
  final_settle: 1.0
generator:
  distance: 2.0
  turn_angle_deg: 90.0
  step_length: 0.25
  step_width: 0.26
  first_foot: left
  lateral_distance: 0.0
  start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
