# A short procedure for tests: the fewest steps that still determine every
# triad (4 affinely independent accelerometer poses, 4 independent gyro
# rates), 1 s averaging, well under a minute on the simulated rig.
name: short
time_limit: 90
# Where the table stands (the simulated rig's default, Brno, x axis north): its x and y turns are
# not paired, so Earth rate (up to 0.003 deg/s, about one sem of a 1 s window) must be in the
# rotations' references. Put your own here.
latitude: 49.2
heading: 0
steps:
  - {command: HOME}
  - {command: STATIC, pos_ia: 0, pos_oa: -90, time: 1, note: "-y up"}
  - {command: STATIC, pos_ia: 0, pos_oa: 0, time: 1, note: "+z up"}
  - {command: ROTATE, speed_ia: 20, time: 1, note: "+z rate"}
  - {command: ROTATE, speed_ia: -20, time: 1, note: "-z rate"}
  - {command: ROTATE, speed_oa: 20, time: 1, note: "+x rate (IA at 0)"}
  - {command: STATIC, pos_ia: 0, pos_oa: 90, time: 1, note: "+y up"}
  - {command: STATIC, pos_ia: 90, pos_oa: 90, time: 1, note: "+x up"}
  - {command: ROTATE, speed_oa: -20, time: 1, note: "+y rate (IA at 90)"}
