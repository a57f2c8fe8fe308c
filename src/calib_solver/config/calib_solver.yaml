# Defaults of the calib_solver node (ROS 2 parameter file): the model options of every solve;
# a request's options_yaml overrides them.
calib_solver:
  ros__parameters:
    # sensor_model: weighted LS of raw = S true + bias, inverted (efficient);
    # correction: the source's M = A U~^T (U~ U~^T)^-1.
    method: sensor_model
    # Weight by 1/sem^2 when every observation of a triad has a sem.
    weighted: true
    # pairing: Earth rate not modelled, the procedure's direction/orientation pairs cancel it
    # (flagged when they do not); known: added from latitude_deg and heading_deg; ignore.
    earth_rate: pairing
    latitude_deg: 49.2     # (old name latitude: read this release only)
    heading_deg: 0.0       # (old name heading: read this release only)
    # Optional terms: gyro sensitivity to specific force, linear temperature term of bias.
    g_sensitivity: false
    temperature: false
    # Flag observations whose residual is beyond this many sigma.
    outlier_sigma: 5.0
