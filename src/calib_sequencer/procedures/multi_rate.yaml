# The source's second scenario (docs/system.md): the six poses, then every
# gyro at 5, 10, 15, 20 and 40 deg/s in both directions about each sensor axis,
# 5 s averaging. Each rate is run +w then -w so the outer axis' cable unwinds;
# outer-axis rotations start from outer angle 0 to keep the cable wrap centred.
name: multi_rate
time_limit: 900
# Where the table stands: Earth rate (15 deg/h) goes into the rotations' references, and the
# solver then leaves it out (earth_rate: ignore). Brno, the source's lab, and the simulated
# rig's default, with the table's x axis pointing north. Put your own here.
latitude: 49.2
heading: 0
steps:
  - {command: HOME}
  - {command: STATIC, pos_ia: 0, pos_oa: 0, time: 5, note: "+z up"}
  - {command: STATIC, pos_ia: 90, pos_oa: 90, time: 5, note: "+x up"}
  - {command: STATIC, pos_ia: 0, pos_oa: 90, time: 5, note: "+y up"}
  - {command: STATIC, pos_ia: -90, pos_oa: 90, time: 5, note: "-x up"}
  - {command: STATIC, pos_ia: 0, pos_oa: -90, time: 5, note: "-y up"}
  - {command: STATIC, pos_ia: 0, pos_oa: -180, time: 5, note: "-z up"}
  - {command: ROTATE, pos_ia: 0, pos_oa: 0, speed_ia: 5, time: 5, note: "+z 5 deg/s (inner axis)"}
  - {command: ROTATE, speed_ia: -5, time: 5, note: "-z 5 deg/s (inner axis)"}
  - {command: ROTATE, speed_ia: 10, time: 5, note: "+z 10 deg/s (inner axis)"}
  - {command: ROTATE, speed_ia: -10, time: 5, note: "-z 10 deg/s (inner axis)"}
  - {command: ROTATE, speed_ia: 15, time: 5, note: "+z 15 deg/s (inner axis)"}
  - {command: ROTATE, speed_ia: -15, time: 5, note: "-z 15 deg/s (inner axis)"}
  - {command: ROTATE, speed_ia: 20, time: 5, note: "+z 20 deg/s (inner axis)"}
  - {command: ROTATE, speed_ia: -20, time: 5, note: "-z 20 deg/s (inner axis)"}
  - {command: ROTATE, speed_ia: 40, time: 5, note: "+z 40 deg/s (inner axis)"}
  - {command: ROTATE, speed_ia: -40, time: 5, note: "-z 40 deg/s (inner axis)"}
  - {command: ROTATE, pos_ia: 0, pos_oa: 0, speed_oa: 5, time: 5, note: "+x 5 deg/s (outer axis, IA at 0)"}
  - {command: ROTATE, speed_oa: -5, time: 5, note: "-x 5 deg/s (outer axis, IA at 0)"}
  - {command: ROTATE, speed_oa: 10, time: 5, note: "+x 10 deg/s (outer axis, IA at 0)"}
  - {command: ROTATE, speed_oa: -10, time: 5, note: "-x 10 deg/s (outer axis, IA at 0)"}
  - {command: ROTATE, speed_oa: 15, time: 5, note: "+x 15 deg/s (outer axis, IA at 0)"}
  - {command: ROTATE, speed_oa: -15, time: 5, note: "-x 15 deg/s (outer axis, IA at 0)"}
  - {command: ROTATE, speed_oa: 20, time: 5, note: "+x 20 deg/s (outer axis, IA at 0)"}
  - {command: ROTATE, speed_oa: -20, time: 5, note: "-x 20 deg/s (outer axis, IA at 0)"}
  - {command: ROTATE, speed_oa: 40, time: 5, note: "+x 40 deg/s (outer axis, IA at 0)"}
  - {command: ROTATE, speed_oa: -40, time: 5, note: "-x 40 deg/s (outer axis, IA at 0)"}
  - {command: ROTATE, pos_ia: 90, pos_oa: 0, speed_oa: 5, time: 5, note: "-y 5 deg/s (outer axis, IA at 90)"}
  - {command: ROTATE, speed_oa: -5, time: 5, note: "+y 5 deg/s (outer axis, IA at 90)"}
  - {command: ROTATE, speed_oa: 10, time: 5, note: "-y 10 deg/s (outer axis, IA at 90)"}
  - {command: ROTATE, speed_oa: -10, time: 5, note: "+y 10 deg/s (outer axis, IA at 90)"}
  - {command: ROTATE, speed_oa: 15, time: 5, note: "-y 15 deg/s (outer axis, IA at 90)"}
  - {command: ROTATE, speed_oa: -15, time: 5, note: "+y 15 deg/s (outer axis, IA at 90)"}
  - {command: ROTATE, speed_oa: 20, time: 5, note: "-y 20 deg/s (outer axis, IA at 90)"}
  - {command: ROTATE, speed_oa: -20, time: 5, note: "+y 20 deg/s (outer axis, IA at 90)"}
  - {command: ROTATE, speed_oa: 40, time: 5, note: "-y 40 deg/s (outer axis, IA at 90)"}
  - {command: ROTATE, speed_oa: -40, time: 5, note: "+y 40 deg/s (outer axis, IA at 90)"}
  - {command: HOME}
