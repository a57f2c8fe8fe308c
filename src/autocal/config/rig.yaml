# The whole rig in one ROS 2 parameter file, one section per node. Each node also runs
# alone with it:  ros2 run <pkg> <pkg> --ros-args --params-file rig.yaml
# `autocal calibrate` adds the serial ports on top (--sim: the simulator's links).
# Every parameter of a node, with its range, is in src/<pkg>/config/<pkg>.yaml; this file
# holds what a rig's operator sets. The table limits are the defaults of docs/system.md ("The rig").
rig_sim:
  ros__parameters:
    layout_file: ""            # empty: autocal_core's layouts/scc4.yaml
    error_model_file: ""       # empty: rig_sim's config/error_model_<layout>.yaml
    seed: 1
    latitude_deg: 49.2         # where the simulated table stands (Brno), x axis north
    heading_deg: 0.0
imu_bridge:
  ros__parameters:
    port: /dev/ttyUSB0         # the BeagleBone's UART (USB serial)
    baud: 921600
    layout_file: ""            # empty: share/autocal_core/layouts/scc4.yaml
    calibration_file: ""       # a calibration.yaml for the calibrated imu/<imu>/data streams
    accel_noise_g: 0.003       # g RMS, covariance diagonals (SCC1300-D02 datasheet)
    gyro_noise_deg_s: 0.06     # deg/s RMS
rotary_table:
  ros__parameters:
    port: /dev/ttyACM0         # ESP301 over USB; RS-232 adapters at 19200 baud
    baud: 921600
    inner_axis: 1
    outer_axis: 2
    max_speed_deg_s: 40.0            # deg/s
    travel_speed_deg_s: 30.0         # deg/s between steps
    accel_deg_s2: 100.0               # deg/s^2
    decel_deg_s2: 100.0               # deg/s^2
    jerk_deg_s3: 1000.0               # deg/s^3 (s_curve)
    trajectory: trapezoidal
    inner_min_deg: -180.0          # deg
    inner_max_deg: 180.0
    outer_min_deg: -180.0
    outer_max_deg: 180.0
    cable_wrap_deg: 360.0          # deg of outer-axis travel from home, every turn counted
    poll_period_s: 0.1           # s
calib_solver:
  ros__parameters:
    method: sensor_model       # or correction: the source's M = A U~^T (U~ U~^T)^-1
    earth_rate: pairing        # pairing, known (latitude_deg, heading_deg) or ignore
    g_sensitivity: false
    temperature: false
    outlier_sigma: 5.0
calib_sequencer:
  ros__parameters:
    output_root: runs          # run directories <time>-<unit>/ go here
    layout_file: ""
    settle_time_s: 0.5           # s at rest before a STATIC window
    rate_settle_time_s: 0.3      # s at a steady rate before a ROTATE window (the 5 Hz filter: docs/sensor-unit.md)
    stream_timeout_s: 1.0        # s without a frame: the sensor stream is lost, the run aborts
    # The limits a procedure is validated against when the table node's cannot be read.
    table:
      max_speed_deg_s: 40.0
      min_speed_deg_s: 0.1
      travel_speed_deg_s: 30.0
      accel_deg_s2: 100.0
      decel_deg_s2: 100.0
      jerk_deg_s3: 1000.0
      trajectory: trapezoidal
      inner_min_deg: -180.0
      inner_max_deg: 180.0
      outer_min_deg: -180.0
      outer_max_deg: 180.0
      cable_wrap_deg: 360.0
uncertainty:
  ros__parameters:
    # The rig's error figures (bounds) the calibration certificate adds to the fit's sigma
    # (autocal_store.uncertainty). URS150BPP stage data, docs/system.md "The rig".
    table_angle_accuracy_deg: 0.03     # absolute accuracy of a stage
    table_wobble_deg: 0.0029           # wobble of a stage
    table_rate_error_relative: 1.0e-4  # velocity stability is not specified by the stage data: assumed
    gravity_relative: 1.0e-4           # local gravity against the 1 g reference (no gravimeter survey)
    fixture_alignment_deg: 0.05        # the unit in its fixture
    heading_deg: 1.0                   # the table's heading, for the Earth rate
    latitude_deg: 49.2                 # where the table stands
