# Parameters of the footstep_publisher node. plan_file empty = config/paper_walk.yaml.
footstep_publisher:
  ros__parameters:
    # Footstep plan YAML (plan_files format); empty = the paper walk config/paper_walk.yaml; a bare file name is looked up in config/
    plan_file: ''
    # Generate the plan from the parameters below instead of plan_file
    generate: false
    # Generated plan: distance to walk forward (m, negative = backward)
    distance: 2.0
    # Generated plan: distance to the left (m)
    lateral_distance: 0.0
    # Generated plan: turn at the end (deg, positive = left)
    turn_angle_deg: 90.0
    # Generated plan: forward step length (m)
    step_length: 0.25
    # Generated plan: lateral distance between the sole centres (m)
    step_width: 0.26
    # Generated plan: foot that steps first, 'left' or 'right'
    first_foot: 'left'
    # Generated plan: single support (s)
    single_support_duration: 0.8
    # Generated plan: double support (s)
    double_support_duration: 0.4
    # Generated plan: initial shift (s)
    initial_shift_duration: 1.0
    # Generated plan: final settle (s)
    final_settle_duration: 1.0
    # Plan start t0 = now + start_delay (s)
    start_delay: 1.0
    # Stamp every pose with its absolute touchdown time
    stamp_touchdowns: true
    # Frame of the plan
    world_frame: 'world'
    # Pose frame_id of left-foot steps
    left_foot_frame: 'l_foot'
    # Pose frame_id of right-foot steps
    right_foot_frame: 'r_foot'
