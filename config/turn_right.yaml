# 1 m forward, then a 90 degree turn to the right in place (13 steps).
name: turn_right
description: 1 m forward, 90 degree turn right
generator:
  distance: 1.0
  turn_angle_deg: -90.0
  step_length: 0.25
  step_width: 0.26
  first_foot: left
