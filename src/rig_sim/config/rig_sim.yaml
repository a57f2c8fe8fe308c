# Defaults of the simulated rig (ros2 run rig_sim rig_sim --ros-args --params-file rig_sim.yaml).
# The rest of the team assumes: layout scc4, 500 Hz internal, decimation 10 (50 Hz frames),
# latitude 49.2 deg, heading 0, R_mount identity, table at 0/0 at start, motors on after MO.
rig_sim:
  ros__parameters:
    table_link: /tmp/autocal_sim/table         # the ESP301's pty, as a stable symlink
    imu_link: /tmp/autocal_sim/imu             # the sensor unit's pty
    layout_file: ""                            # empty: autocal_core's layouts/scc4.yaml
    error_model_file: ""                       # empty: rig_sim's config/error_model_<layout>.yaml
    truth_file: /tmp/autocal_sim/truth.yaml
    seed: 0
    run_index: 0                               # the unit's earlier runs: ages it by the error model's run_drift
    latitude_deg: 49.2                         # Brno
    heading_deg: 0.0
    mount: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    lever_arm_m: [0.0, 0.0, 0.0]
    inner_axis: 1
    outer_axis: 2
    internal_rate_hz: 0.0                      # 0: the error model's (500)
    decimation: 0                              # 0: the error model's (10)
    filter_cutoff_hz: 0.0                      # 0: the error model's (5 Hz)
    chunk_s: 0.02
    reply_latency_s: 0.001
    slow_reply_probability: 0.0
    slow_reply_s: 0.33
    lost_reply_probability: 0.0                # ESP301 replies lost at random (soak)
    garbled_reply_probability: 0.0             # ESP301 replies garbled at random (soak)
    stall_after_limit_s: 3.0
    motors_on: false
    table_fault: ""                            # "", no_reply, garbled, stall_after_limit, vanish
    fault_flipped_bytes: 0.0                   # link faults: probability per frame
    fault_dropped_frames: 0.0
    fault_truncated_frames: 0.0
    fault_garbage_inserts: 0.0
    fault_ff_runs: 0.0
    fault_reconnects: 0.0
    reconnect_down_s: 0.5
