# Straight walk, 3 m forward: 12 steps of 0.25 m plus the closing step (13).
name: straight_3m
description: 3 m forward, no turn
generator:
  distance: 3.0
  turn_angle_deg: 0.0
  step_length: 0.25
  step_width: 0.26
  first_foot: left
