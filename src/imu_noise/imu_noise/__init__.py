"""Noise characterisation (Allan deviation, IEEE Std 952 fits), static detection and table-free calibration of IMU recordings, free of ROS."""
