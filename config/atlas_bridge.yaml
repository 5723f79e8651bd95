# Parameters of the atlas_bridge node (PyBullet Atlas closing the planner's loop).
# Every parameter is declared with a description and range in the node; see
# `zmp_lqr_ros/nodes/atlas_bridge.py`. Times are simulated seconds unless noted.
atlas_bridge:
  ros__parameters:
    physics_rate: 1000              # Hz, fixed physics step (read-only)
    control_rate: 500               # Hz, whole-body controller (torques held between ticks)
    controller: qp  # or jacobian_transpose (doc/qp_controller.md); read-only
    publish_rate: 250.0             # Hz, /clock and sensing topics
    joint_state_rate: 50.0          # Hz, joint_states (read-only)
    diagnostics_rate: 2.0           # Hz
    real_time_factor: 1.0           # speed limit, multiple of real time; 0 = as fast as possible
    gui: false                      # PyBullet window (read-only)
    foot_tracking_gain_scale: 1.0   # swing-foot position gains scale; 0.1 = paper Fig. 4
    feedback_gain_scale: 1.0        # scale of K1 (x - x_nom); 0 = open-loop nominal replay
    push_force: 0.0                 # N along world +y (negative = -y)
    push_time: -1.0                 # s after the plan start; negative = no push
    push_duration: 0.1              # s
    wait_for_replan: false          # lockstep: hold sim time after a contact change until
                                    # the planner's replan arrives
    replan_wait_timeout: 0.5        # wall s, longest lockstep wait
    wait_for_plan: false            # hold sim time at its start until the first plan arrives
    wait_for_subscribers: 0         # ... and until this many com_state subscribers exist
    # contact detection: the same numbers as the planner (zmp_planner)
    contact_force_threshold: 50.0   # N
    contact_force_hysteresis: 20.0  # N
    contact_debounce: 0.01          # s
    # fall detector (read-only)
    fall_height: 0.55               # m, pelvis height
    fall_tilt_deg: 40.0             # deg, pelvis tilt
    # default step timing when a footstep has no touchdown stamp: as the planner
    single_support_duration: 0.8
    double_support_duration: 0.4
    initial_shift_duration: 1.0
    final_settle_duration: 1.0
    initial_pose: [0.0, 0.0, 0.0]   # spawn stance midline x, y, yaw (read-only)
    stance_width: 0.26              # m between the sole centres when standing (read-only)
    world_frame: world
    left_foot_frame: l_foot
    right_foot_frame: r_foot
    max_steps: 1000
    # sensing: sensor models + state estimator (doc/state_estimation.md); read-only
    sensing: estimated              # estimated | ideal (the simulator's exact state)
    ground_truth_rate: 50.0         # Hz, ground_truth/* (analysis only)
    imu_frame: pelvis               # frame id of imu/data
    sensor_seed: 0
    joint_position_resolution: 0.0002   # encoder quantization step (rad)
    joint_position_noise: 0.0001        # encoder white noise std (rad)
    joint_velocity_cutoff_hz: 50.0      # Hz, low-pass on the differentiated encoder positions
    joint_effort_noise: 2.0             # joint torque white noise std (N m)
    imu_orientation_noise: 0.001        # roll/pitch noise std of the IMU attitude filter (rad)
    imu_yaw_drift_rate: 0.0001          # yaw drift of the IMU attitude filter (rad/s)
    imu_yaw_random_walk: 0.0001         # yaw random walk of the IMU attitude filter (rad/sqrt(s))
    gyro_noise: 0.001                   # gyro white noise std (rad/s)
    gyro_bias: 0.0001                   # gyro bias std per axis, drawn once (rad/s)
    accelerometer_noise: 0.03           # accelerometer white noise std (m/s^2)
    accelerometer_bias: 0.01            # accelerometer bias std per axis, drawn once (m/s^2)
    force_noise: 3.0                    # foot F/T force white noise std per axis (N)
    torque_noise: 0.3                   # foot F/T torque white noise std per axis (N m)
    joint_delay: 0.002                  # encoder to controller delay (s, whole control periods)
    imu_delay: 0.002                    # IMU to controller delay (s, whole control periods)
    force_torque_delay: 0.002           # foot F/T to controller delay (s, whole control periods)
