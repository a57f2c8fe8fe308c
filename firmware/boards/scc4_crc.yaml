# The reference sensor unit's wiring for the layout with frame checksums,
# src/autocal_core/layouts/scc4_crc.yaml: the wiring of scc4.yaml; the crc field (frame.crc) is
# computed by the firmware (fw_frame_seal), not wired, so it is not listed.
# Modules 1, 2, 4: SCC1300-D02; module 3: SCC1300-D04. cs_*: chip-select numbers of the port
# (the BeagleBone port maps number n to the n-th spidev device it is given).
layout: scc4_crc
modules:
  m1: {variant: D02, cs_gyro: 0, cs_accel: 1}
  m2: {variant: D02, cs_gyro: 2, cs_accel: 3}
  m3: {variant: D04, cs_gyro: 4, cs_accel: 5}
  m4: {variant: D02, cs_gyro: 6, cs_accel: 7}
# field (sensor.axis) -> module.channel (rate, gyro_temp, accel_x, accel_y, accel_z, accel_temp)
# or status (the unit's status word, fw/unit.h) or zero.
fields:
  gyro1.rate: m1.rate
  gyro2.rate: m2.rate
  gyro3.rate: m3.rate
  gyro4.rate: m4.rate
  gyro1.temp: m1.gyro_temp
  gyro2.temp: m2.gyro_temp
  gyro3.temp: m3.gyro_temp
  gyro4.temp: m4.gyro_temp
  reserved.r1: status
  reserved.r2: zero
  acc1.temp: m1.accel_temp
  acc1.x: m1.accel_x
  acc1.y: m1.accel_y
  acc1.z: m1.accel_z
  acc2.temp: m2.accel_temp
  acc2.x: m2.accel_x
  acc2.y: m2.accel_y
  acc2.z: m2.accel_z
  acc3.temp: m3.accel_temp
  acc3.x: m3.accel_x
  acc3.y: m3.accel_y
  acc3.z: m3.accel_z
  acc4.temp: m4.accel_temp
  acc4.x: m4.accel_x
  acc4.y: m4.accel_y
  acc4.z: m4.accel_z
