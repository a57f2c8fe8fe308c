# The source's basic six-position procedure (docs/system.md): every
# accelerometer at +1 g and -1 g on each sensor axis, every gyro at +10 and
# -10 deg/s about each sensor axis, 5 s averaging. References are computed
# from the table angles and rates (docs/kinematics.md); poses per its table:
# (0, 0) +z, (0, 180) = (0, -180) -z, (0, 90) +y, (0, -90) -y,
# (90, 90) +x, (-90, 90) -x. Inner-axis rotation: gyro z reads +w; outer-axis
# rotation at theta_IA = 0: gyro x reads +w, at theta_IA = 90: gyro y reads -w.
# Rotations alternate direction so the outer axis' cable unwinds again.
name: six_position
time_limit: 300
# Where the table stands: Earth rate (15 deg/h) goes into the rotations' references, and the
# solver then leaves it out (earth_rate: ignore). Brno, the source's lab, and the simulated
# rig's default, with the table's x axis pointing north. Put your own here.
latitude: 49.2
heading: 0
steps:
  - {command: HOME}
  - {command: STATIC, pos_ia: 0, pos_oa: 0, time: 5, note: "+z up"}
  - {command: ROTATE, speed_ia: 10, time: 5, note: "+z rate (inner axis)"}
  - {command: ROTATE, speed_ia: -10, time: 5, note: "-z rate (inner axis)"}
  - {command: ROTATE, pos_ia: 0, pos_oa: 0, speed_oa: 10, time: 5, note: "+x rate (outer axis, IA at 0)"}
  - {command: ROTATE, speed_oa: -10, time: 5, note: "-x rate (outer axis, IA at 0)"}
  - {command: ROTATE, pos_ia: 90, pos_oa: 0, speed_oa: -10, time: 5, note: "+y rate (outer axis, IA at 90)"}
  - {command: ROTATE, speed_oa: 10, time: 5, note: "-y rate (outer axis, IA at 90)"}
  - {command: STATIC, pos_ia: 90, pos_oa: 90, time: 5, note: "+x up"}
  - {command: STATIC, pos_ia: 0, pos_oa: 90, time: 5, note: "+y up"}
  - {command: STATIC, pos_ia: -90, pos_oa: 90, time: 5, note: "-x up"}
  - {command: STATIC, pos_ia: 0, pos_oa: -90, time: 5, note: "-y up"}
  - {command: STATIC, pos_ia: 0, pos_oa: -180, time: 5, note: "-z up"}
  - {command: HOME}
