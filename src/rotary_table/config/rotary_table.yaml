# Defaults of the rotary_table node (ros2 run rotary_table rotary_table --ros-args --params-file this file).
# Limits: docs/system.md ("The rig"); each is checked against its absolute bounds at start-up.
rotary_table:
  ros__parameters:
    port: /dev/ttyACM0       # the ESP301's USB serial port; RS-232 adapters run at 19200
    baud: 921600             # 19200 (RS-232) or 921600 (USB)
    inner_axis: 1            # controller axis of the inner table axis (IA)
    outer_axis: 2            # controller axis of the outer table axis (OA)
    max_speed_deg_s: 40.0          # deg/s, 0.1..40
    min_speed_deg_s: 0.1           # deg/s, 0.1..40
    travel_speed_deg_s: 30.0       # deg/s, moves and homing when a goal gives no speed
    accel_deg_s2: 100.0             # deg/s^2, 0.1..160
    decel_deg_s2: 100.0             # deg/s^2, 0.1..160
    jerk_deg_s3: 1000.0             # deg/s^3, used by the s_curve trajectory
    trajectory: trapezoidal  # trapezoidal or s_curve
    inner_min_deg: -180.0        # deg, move_to targets; bounds -360..360
    inner_max_deg: 180.0
    outer_min_deg: -180.0
    outer_max_deg: 180.0
    cable_wrap_deg: 360.0        # deg, outer axis' total travel from home, every turn counted
    poll_period_s: 0.1         # s, positions, rates, motion done and errors
    read_timeout_s: 0.5        # s, one controller reply
    reconnect_period_s: 1.0    # s
    diagnostics_period_s: 1.0  # s
    home_mode: 1             # OR1: home switch + index
    home_timeout_s: 60.0       # s
    timeout_margin_s: 2.0      # s added to a motion's planned duration
    steady_tolerance_deg_s: 0.1    # deg/s
    position_tolerance_deg: 0.01 # deg
    require_home: true       # move_to and rotate wait for a successful home (the wrap counts from home)
