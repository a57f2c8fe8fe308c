"""What every autocal package shares, free of ROS: kinematics, the frame layout, the calibration, YAML inputs."""
