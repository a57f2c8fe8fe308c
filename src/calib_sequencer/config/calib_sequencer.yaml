# Defaults of the calib_sequencer node (ROS 2 parameter file).
calib_sequencer:
  ros__parameters:
    # Where run directories (<time>-<unit>/) are made when the goal names none.
    # Durations are named <name>_s; the names without _s (the previous release's) are still read, with a warning.
    output_root: runs
    # The sensor unit's layout; empty: share/autocal_core/layouts/scc4.yaml.
    layout_file: ""
    # Seconds at rest after a move before a STATIC or REMOVE_OFFSET window opens.
    settle_time_s: 0.5
    # Seconds after the table reports a steady rate before a ROTATE window opens (sensor filter delay).
    rate_settle_time_s: 0.3
    # Seconds a rotation is held past its window's planned end: the table stops itself then if the sequencer has
    # not stopped it already (it does, at once, when the window is complete); the cable-wrap check counts it.
    stop_latency_s: 1.0
    # Seconds the table's home search spends at home after driving there (for the plan's time estimate).
    home_search_time_s: 0.3
    # Seconds without a raw frame after which the sensor stream counts as lost (the run aborts).
    stream_timeout_s: 1.0
    # Seconds a table action may run beyond its planned duration before the run aborts.
    command_margin_s: 20.0
    # Seconds to wait for the table and solver servers to appear.
    server_timeout_s: 10.0
    # Seconds the solve service may take.
    solve_timeout_s: 120.0
    # Solver options passed as YAML (earth_rate, ...); empty: the solver's defaults.
    solver_options_yaml: ""
    # The table's limits the procedure is validated against when the rotary_table node's own
    # cannot be read (named as its parameters are; docs/system.md, source defaults).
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
