# Noise characterisation (autocal noise): the table at rest at a chosen pose for 3 h while everything is
# recorded; then `autocal noise RUN` gives the Allan deviation and the IEEE Std 952 terms of every axis.
# Change the pose (here +z up) and the time (s) to taste; nothing is averaged and no calibration is solved.
name: noise
time_limit: 11000
steps:
  - {command: HOME}
  - {command: MOVE, pos_ia: 0, pos_oa: 0, note: "+z up"}
  - {command: WAIT, time: 10800, note: "3 h at rest"}
