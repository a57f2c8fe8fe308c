# Defaults of the imu_bridge node (ros2 run imu_bridge imu_bridge --ros-args --params-file this file).
imu_bridge:
  ros__parameters:
    port: /dev/ttyUSB0
    baud: 921600
    layout_file: ""          # empty: share/autocal_core/layouts/scc4.yaml
    calibration_file: ""     # calib_solver's calibration YAML; empty: raw data only
    calibration_unit: ""     # or: this unit's calibration in force from the calibration store
    store: ""                # the store for calibration_unit (SQLite file, postgresql:// URL); empty: $AUTOCAL_STORE
    frame_id_prefix: ""
    frame_ids: [""]          # per-IMU frame_id overrides, "imu=frame_id"; empty: the layout's frame_id
    qos: reliable            # or sensor_data (best effort), as a robot's graph may want
    rate_hz: 0.0             # 0: the layout's rate_hz
    # Covariance diagonals: SCC1300-D02 datasheet noise; the D04 module (sensors gyro3, acc3) is noisier.
    accel_noise_g: 0.003     # g RMS (old name accel_noise: read this release only)
    gyro_noise_deg_s: 0.06   # deg/s RMS (old name gyro_noise: read this release only)
    sensor_noise: ["gyro3=0.14", "acc3=0.005"]
    noise_file: ""           # a noise.yaml of `autocal noise RUN`: each field's measured noise, ahead of the figures above
    reconnect_min_s: 0.2
    reconnect_max_s: 5.0
    confirm_silence_s: 0.0005  # a frame followed by this much silence has its length proven
    reader_priority: 0         # 1-99: SCHED_FIFO for the port's reading thread (a robot's driver; docs/lab.md)
    diagnostics_period_s: 1.0
    queue_depth: 100
    publish_temperature: true
    temperature_decimation: 1
    publish_raw_frame: true
    # Range switching of the doubled y gyro (D02 +/-100 deg/s, D04 +/-300 deg/s); empty: off.
    range_switch_low: ""     # gyro_lo to switch on
    range_switch_high: gyro_hi
    range_switch_threshold: 90.0
    range_switch_hysteresis: 10.0
