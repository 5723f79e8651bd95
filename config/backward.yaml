# Backward walk, 1 m, shorter steps (0.15 m): 7 steps plus the closing step.
name: backward
description: 1 m backward
generator:
  distance: -1.0
  turn_angle_deg: 0.0
  step_length: 0.15
  step_width: 0.26
  first_foot: left
