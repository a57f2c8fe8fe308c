# The reference sensor unit (scc4.yaml) with a frame checksum: the same fields, then a CRC-16
# (docs/contracts.md, "Layout file"). 124-byte frames: 8 x 0xFF, "SC4C", float32 sample
# counter, the fields below as float32 LE; the last slot holds the CRC-16/CCITT-FALSE of
# bytes 12..119 (counter and fields) as an integer-valued float32. A distinct frame_id, so a
# bridge given the other layout finds no frames instead of misreading them.
frame_id: SC4C
rate_hz: 50
fields:
  # bytes 16..55: the gyro block
  - {sensor: gyro1, axis: rate, kind: gyro, unit: deg/s, show: true}
  - {sensor: gyro2, axis: rate, kind: gyro, unit: deg/s, show: true}
  - {sensor: gyro3, axis: rate, kind: gyro, unit: deg/s, show: true}
  - {sensor: gyro4, axis: rate, kind: gyro, unit: deg/s, show: true}
  - {sensor: gyro1, axis: temp, kind: temp, unit: degC}
  - {sensor: gyro2, axis: temp, kind: temp, unit: degC}
  - {sensor: gyro3, axis: temp, kind: temp, unit: degC}
  - {sensor: gyro4, axis: temp, kind: temp, unit: degC}
  - {sensor: reserved, axis: r1, kind: other, unit: "1"}  # the firmware's status word (firmware/README.md)
  - {sensor: reserved, axis: r2, kind: other, unit: "1"}
  # bytes 56..119: four accelerometer blocks (temperature, x, y, z)
  - {sensor: acc1, axis: temp, kind: temp, unit: degC}
  - {sensor: acc1, axis: x, kind: accel, unit: g, show: true}
  - {sensor: acc1, axis: y, kind: accel, unit: g, show: true}
  - {sensor: acc1, axis: z, kind: accel, unit: g, show: true}
  - {sensor: acc2, axis: temp, kind: temp, unit: degC}
  - {sensor: acc2, axis: x, kind: accel, unit: g}
  - {sensor: acc2, axis: y, kind: accel, unit: g}
  - {sensor: acc2, axis: z, kind: accel, unit: g}
  - {sensor: acc3, axis: temp, kind: temp, unit: degC}
  - {sensor: acc3, axis: x, kind: accel, unit: g}
  - {sensor: acc3, axis: y, kind: accel, unit: g}
  - {sensor: acc3, axis: z, kind: accel, unit: g}
  - {sensor: acc4, axis: temp, kind: temp, unit: degC}
  - {sensor: acc4, axis: x, kind: accel, unit: g}
  - {sensor: acc4, axis: y, kind: accel, unit: g}
  - {sensor: acc4, axis: z, kind: accel, unit: g}
  # bytes 120..123: the checksum of bytes 12..119
  - {sensor: frame, axis: crc, kind: crc}
triads:
  # Two gyro triads share x and z; y is the D02 (gyro2) or the D04 (gyro3).
  gyro_lo: {kind: gyro, x: gyro1.rate, y: gyro2.rate, z: gyro4.rate}
  gyro_hi: {kind: gyro, x: gyro1.rate, y: gyro3.rate, z: gyro4.rate}
  acc1: {kind: accel, x: acc1.x, y: acc1.y, z: acc1.z}
  acc2: {kind: accel, x: acc2.x, y: acc2.y, z: acc2.z}
  acc3: {kind: accel, x: acc3.x, y: acc3.y, z: acc3.z}
  acc4: {kind: accel, x: acc4.x, y: acc4.y, z: acc4.z}
imus:
  imu1: {accel: acc1, gyro: gyro_lo, frame_id: imu1_link}
  imu2: {accel: acc2, gyro: gyro_lo, frame_id: imu2_link}
  imu3: {accel: acc3, gyro: gyro_hi, frame_id: imu3_link}
  imu4: {accel: acc4, gyro: gyro_lo, frame_id: imu4_link}
