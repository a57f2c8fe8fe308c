# The source's reduced unit (layout src/autocal_core/layouts/six_dof.yaml): three SCC1300-D02
# modules with their gyros on x, y and z; the accelerometer and temperatures of module 1.
layout: six_dof
modules:
  m1: {variant: D02, cs_gyro: 0, cs_accel: 1}
  m2: {variant: D02, cs_gyro: 2, cs_accel: 3}
  m3: {variant: D02, cs_gyro: 4, cs_accel: 5}
fields:
  acc.x: m1.accel_x
  acc.y: m1.accel_y
  acc.z: m1.accel_z
  gyro.x: m1.rate
  gyro.y: m2.rate
  gyro.z: m3.rate
  acc.temp: m1.accel_temp
  gyro.temp: m1.gyro_temp
