# Parameters of the zmp_planner node (zmp_planner --ros-args --params-file config/planner.yaml).
# Defaults = the values declared in zmp_lqr_ros/nodes/zmp_planner.py. com_height, Q and R are the
# walking defaults of the Atlas-like model (LIPM height 1.14 m, Q = I, R = 1e-3 I); timing as in
# the shared defaults (single 0.8 s, double 0.4 s, shift 1.0 s, settle 1.0 s).
zmp_planner:
  ros__parameters:
    # COM height above the ground (m) of the LIPM; changing it recomputes S1 once and replans
    com_height: 1.14
    # Gravitational acceleration (m/s^2)
    gravity: 9.81
    # Q: ZMP tracking weight, 2x2 row-major, symmetric positive definite
    zmp_weight: [1.0, 0.0, 0.0, 1.0]
    # R: COM acceleration weight, 2x2 row-major, symmetric positive definite
    input_weight: [0.001, 0.0, 0.0, 0.001]
    # Default single support duration (s), used for steps whose pose stamp is zero
    single_support_duration: 0.8
    # Double support duration after each touchdown (s)
    double_support_duration: 0.4
    # Initial double support shifting the ZMP onto the first stance foot (s)
    initial_shift_duration: 1.0
    # Hold at the final feet midpoint at the end of a plan (s)
    final_settle_duration: 1.0
    # ZMP reference through the sole centres: 'linear' or 'cubic'
    interpolation: 'linear'
    # Largest spacing (s) of published trajectory points (a point is also put at every ZMP break
    # and 1 us before it); see doc/planner_node.md for the reconstruction error
    sample_period: 0.2
    # Frame of the footstep plan, foot poses, COM state and outputs
    world_frame: 'world'
    # Pose frame_id naming the left foot in a footstep Path
    left_foot_frame: 'l_foot'
    # Pose frame_id naming the right foot in a footstep Path
    right_foot_frame: 'r_foot'
    # Normal force (N) above which a foot is in contact (hysteresis >= 1 N, debounce >= 0.5 ms)
    contact_force_threshold: 50.0
    # Contact ends below threshold - hysteresis (N)
    contact_force_hysteresis: 20.0
    # A contact change must hold this long (s) before it counts
    contact_debounce: 0.01
    # Replan on every touchdown and lift-off
    replan_on_contact: true
    # Smallest time (s, node clock) between two replans on contact changes; changes in between
    # are coalesced into one replan at most one interval later
    min_replan_interval: 0.02
    # Largest age (s, node clock minus stamp) of com_state and of a foot pose that a replan
    # uses; older: the previous plan's predicted state and the planned foot placement, WARN
    max_state_age: 0.1
    # Largest number of footsteps accepted in a plan
    max_steps: 200
    # Largest distance (m) of a step target from the stance foot
    max_step_length: 1.0
    # Left sole x, y, yaw used until a left foot pose is received
    default_left_foot: [0.0, 0.13, 0.0]
    # Right sole x, y, yaw used until a right foot pose is received
    default_right_foot: [0.0, -0.13, 0.0]
    # Period (s) of the diagnostics status
    diagnostics_period: 1.0
    # Smallest period (s) between footstep_markers updates
    markers_period: 0.5
