"""Recordings for the noise tests: a foreign rosbag2 MCAP bag of sensor_msgs/Imu written by rosbags (not autocal's recorder)."""

import pathlib

import numpy as np


def write_rosbags_imu_bag(path, rate_hz, seconds, accel_n, accel_k, gyro_n, gyro_k, seed=0, topic="/robot/imu",
                          frame_id="imu_link", gravity=(0.0, 0.0, 9.81)):
    """A rosbag2 directory (MCAP storage) with one sensor_msgs/Imu topic: white noise N (per sqrt(Hz)) plus a
    random walk K (per sqrt(s)) on every axis, SI units. Returns the bag directory."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    Imu = store.types["sensor_msgs/msg/Imu"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    rng = np.random.default_rng(seed)
    n = int(rate_hz * seconds)
    dt = 1.0 / rate_hz
    white = rng.standard_normal((n, 6)) * np.r_[[accel_n] * 3, [gyro_n] * 3] * np.sqrt(rate_hz)
    walk = np.cumsum(rng.standard_normal((n, 6)) * np.r_[[accel_k] * 3, [gyro_k] * 3] * np.sqrt(dt), axis=0)
    values = white + walk + np.r_[gravity, [0.0, 0.0, 0.0]]
    path = pathlib.Path(path)
    cov = np.zeros(9)
    t0 = 1_700_000_000_000_000_000
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topic, Imu.__msgtype__, typestore=store)
        for i in range(n):
            stamp = t0 + int(round(i * dt * 1e9))
            msg = Imu(header=Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=frame_id),
                      orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=cov,
                      angular_velocity=Vector3(x=values[i, 3], y=values[i, 4], z=values[i, 5]),
                      angular_velocity_covariance=cov,
                      linear_acceleration=Vector3(x=values[i, 0], y=values[i, 1], z=values[i, 2]),
                      linear_acceleration_covariance=cov)
            writer.write(conn, stamp, store.serialize_cdr(msg, Imu.__msgtype__))
    return path, values
