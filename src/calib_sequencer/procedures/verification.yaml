# The verification procedure: poses and rates that the calibration procedures
# (six_position, multi_rate, short) never use, so a calibration is checked on data it
# was not fitted to. Tilts of 45 deg put gravity on two or three sensor axes at once;
# the rotations run at 12 and 25 deg/s, one of them about the outer axis with the inner
# axis at 45 deg, so two gyro axes turn together. `autocal verify` applies the
# calibration in force to every window and compares with the references (docs/kinematics.md):
# a triad passes when its largest residual is within the acceptance limit of its kind.
name: verification
time_limit: 400
latitude: 49.2
heading: 0
acceptance:
  accel_mg: 2.0        # largest |calibrated - reference| of an accelerometer axis, mg
  gyro_deg_s: 0.05     # of a gyro axis, deg/s
steps:
  - {command: HOME}
  - {command: STATIC, pos_ia: 0, pos_oa: 45, time: 5, note: "tilted 45 deg about x"}
  - {command: STATIC, pos_ia: 45, pos_oa: 45, time: 5, note: "gravity on x, y and z"}
  - {command: STATIC, pos_ia: 135, pos_oa: 45, time: 5}
  - {command: STATIC, pos_ia: -90, pos_oa: -45, time: 5}
  - {command: STATIC, pos_ia: 45, pos_oa: 135, time: 5, note: "upside down, tilted"}
  - {command: STATIC, pos_ia: -45, pos_oa: -135, time: 5}
  - {command: ROTATE, pos_ia: 0, pos_oa: 45, speed_ia: 25, time: 5, note: "+z at 25 deg/s, tilted"}
  - {command: ROTATE, speed_ia: -12, time: 5, note: "-z at 12 deg/s"}
  - {command: ROTATE, pos_ia: 45, pos_oa: 0, speed_oa: 12, time: 5, note: "x and y together (IA at 45)"}
  - {command: ROTATE, speed_oa: -25, time: 5, note: "x and y together, back"}
  - {command: HOME}
