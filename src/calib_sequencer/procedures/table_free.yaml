# The table-free calibration on the rig (autocal calibrate --table-free): the table stands at 36 random
# orientations (gravity spread over the sphere, rig_sim.tumble.random_poses(36, seed=2026)), a 15 s rest
# first, then 4 s at each pose. The table-free solver (autocal recalibrate --table-free) never reads the
# poses or references: it finds the static intervals in the data and fits |a| = g, then integrates the gyro
# between them; the same run also gives the table method's accelerometer calibration to compare with.
name: table_free
time_limit: 1200
steps:
  - {command: HOME}
  - {command: STATIC, pos_ia: 175.9, pos_oa: -24.3, time: 15, note: "initial rest"}
  - {command: STATIC, pos_ia: -138.9, pos_oa: 115.6, time: 4}
  - {command: STATIC, pos_ia: -36.4, pos_oa: 70.0, time: 4}
  - {command: STATIC, pos_ia: -1.0, pos_oa: -47.3, time: 4}
  - {command: STATIC, pos_ia: -155.3, pos_oa: -129.1, time: 4}
  - {command: STATIC, pos_ia: -117.3, pos_oa: 74.5, time: 4}
  - {command: STATIC, pos_ia: 146.0, pos_oa: 141.6, time: 4}
  - {command: STATIC, pos_ia: -126.3, pos_oa: -114.8, time: 4}
  - {command: STATIC, pos_ia: 148.9, pos_oa: -50.8, time: 4}
  - {command: STATIC, pos_ia: -148.2, pos_oa: 120.5, time: 4}
  - {command: STATIC, pos_ia: -60.9, pos_oa: 125.9, time: 4}
  - {command: STATIC, pos_ia: -53.9, pos_oa: 86.0, time: 4}
  - {command: STATIC, pos_ia: -116.5, pos_oa: -16.7, time: 4}
  - {command: STATIC, pos_ia: -14.3, pos_oa: 132.6, time: 4}
  - {command: STATIC, pos_ia: 3.5, pos_oa: 53.1, time: 4}
  - {command: STATIC, pos_ia: 26.4, pos_oa: -144.0, time: 4}
  - {command: STATIC, pos_ia: 146.0, pos_oa: -101.8, time: 4}
  - {command: STATIC, pos_ia: 90.7, pos_oa: 113.4, time: 4}
  - {command: STATIC, pos_ia: -94.2, pos_oa: 149.9, time: 4}
  - {command: STATIC, pos_ia: 40.2, pos_oa: -30.3, time: 4}
  - {command: STATIC, pos_ia: 43.8, pos_oa: -65.6, time: 4}
  - {command: STATIC, pos_ia: 29.0, pos_oa: 153.2, time: 4}
  - {command: STATIC, pos_ia: -164.0, pos_oa: -153.2, time: 4}
  - {command: STATIC, pos_ia: 170.8, pos_oa: 115.4, time: 4}
  - {command: STATIC, pos_ia: -158.5, pos_oa: 22.8, time: 4}
  - {command: STATIC, pos_ia: -31.1, pos_oa: 25.1, time: 4}
  - {command: STATIC, pos_ia: -177.8, pos_oa: -100.7, time: 4}
  - {command: STATIC, pos_ia: -177.0, pos_oa: 55.6, time: 4}
  - {command: STATIC, pos_ia: -44.4, pos_oa: 106.0, time: 4}
  - {command: STATIC, pos_ia: -105.2, pos_oa: 103.3, time: 4}
  - {command: STATIC, pos_ia: 136.1, pos_oa: -127.2, time: 4}
  - {command: STATIC, pos_ia: 44.6, pos_oa: -39.1, time: 4}
  - {command: STATIC, pos_ia: -145.7, pos_oa: 63.2, time: 4}
  - {command: STATIC, pos_ia: -47.8, pos_oa: -88.6, time: 4}
  - {command: STATIC, pos_ia: -132.3, pos_oa: 48.3, time: 4}
  - {command: STATIC, pos_ia: -141.8, pos_oa: -176.8, time: 4}
