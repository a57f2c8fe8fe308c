# The source's reduced sensor unit: one 6-DOF IMU plus two temperatures.
# 8 x 0xFF, "IMU6", float32 sample counter, then 8 float32 fields: 48-byte frames.
frame_id: IMU6
rate_hz: 50
fields:
  - {sensor: acc, axis: x, kind: accel, unit: g, show: true}
  - {sensor: acc, axis: y, kind: accel, unit: g, show: true}
  - {sensor: acc, axis: z, kind: accel, unit: g, show: true}
  - {sensor: gyro, axis: x, kind: gyro, unit: deg/s, show: true}
  - {sensor: gyro, axis: y, kind: gyro, unit: deg/s, show: true}
  - {sensor: gyro, axis: z, kind: gyro, unit: deg/s, show: true}
  - {sensor: acc, axis: temp, kind: temp, unit: degC}
  - {sensor: gyro, axis: temp, kind: temp, unit: degC}
triads:
  acc: {kind: accel, x: acc.x, y: acc.y, z: acc.z}
  gyro: {kind: gyro, x: gyro.x, y: gyro.y, z: gyro.z}
imus:
  imu: {accel: acc, gyro: gyro, frame_id: imu_link}
