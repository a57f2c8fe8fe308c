# Error model for noise characterisation (autocal noise, bench/imu_noise.py): the scc4 unit's sensors
# (error_model_scc4.yaml, same mountings and draws) at 200 Hz frames, with the three IEEE Std 952 terms
# per axis well inside a 3 h recording: white noise (from noise_rms at the internal rate), bias
# instability B as flicker noise (bias_flicker, unit; Allan deviation floor 0.664 B), and rate /
# acceleration random walk K (bias_random_walk, unit/sqrt(s)). The noise crosses the floor near 0.3 s and
# the walk near 1 s, so each term can be read within 10 % from 3 h (a noisy unit, on purpose). No Gauss-Markov bias here.
format: autocal-error-model/1
layout: [SCC4, SC4C]              # the layouts' frame_ids (scc4, scc4_crc: same sensors), checked at load
firmware:                         # the BeagleBone's chain (docs/sensor-unit.md)
  internal_rate_hz: 1000
  decimation: 5                   # averaging 5 samples: 200 Hz frames
  filter_cutoff_hz: 40.0          # a 200 Hz stream's bandwidth: the white noise shows from 0.05 s
temperature:                      # the unit's temperature since start (no thermal chamber: constant)
  start_c: 25.0
  reference_c: 25.0               # bias and scale are the drawn values at this temperature
  drift_c_per_h: 0.0
  amplitude_c: 0.0
  period_s: 600.0
models:                           # datasheet figures and LSB: docs/sensor-unit.md
  SCC1300-D02:
    accel: {range: 2.0, counts_per_unit: 1800, noise_rms: 0.003}   # g, LSB/g, g RMS per sample
    gyro: {range: 100.0, counts_per_unit: 50, noise_rms: 0.06}     # deg/s, LSB/(deg/s), deg/s RMS
  SCC1300-D04:
    accel: {range: 6.0, counts_per_unit: 650, noise_rms: 0.005}
    gyro: {range: 300.0, counts_per_unit: 18, noise_rms: 0.14}
draw:                             # standard deviations of the drawn parameters
  accel: {bias: 0.02, scale: 0.01, misalignment: 0.005, bias_tc: 0.0001, scale_tc: 0.00005}
  gyro: {bias: 0.5, scale: 0.01, misalignment: 0.005, bias_tc: 0.005, scale_tc: 0.00005}
sensors:
  # mounting: the unit axis each module axis (x, y, z) points along. bias_instability: a
  # first-order Gauss-Markov bias (steady sigma, correlation time), starting at 0 so the truth
  # holds at start; about 1 deg/h for the gyros.
  gyro1:
    kind: gyro
    model: SCC1300-D02
    channels: {x: gyro1.rate}
    temperature: gyro1.temp
    temperature_offset_c: 1.5     # self-heating of the module
    mounting: [+x, +y, +z]
    bias_flicker: 0.0052            # deg/s (19 deg/h)
    bias_random_walk: 0.0060        # deg/s/sqrt(s)
  gyro2:
    kind: gyro
    model: SCC1300-D02
    channels: {x: gyro2.rate}
    temperature: gyro2.temp
    temperature_offset_c: 1.2
    mounting: [+y, -x, +z]
    bias_flicker: 0.0052            # deg/s (19 deg/h)
    bias_random_walk: 0.0060        # deg/s/sqrt(s)
  gyro3:
    kind: gyro
    model: SCC1300-D04
    channels: {x: gyro3.rate}
    temperature: gyro3.temp
    temperature_offset_c: 1.8
    mounting: [+y, +z, +x]
    bias_flicker: 0.0122
    bias_random_walk: 0.0140
  gyro4:
    kind: gyro
    model: SCC1300-D02
    channels: {x: gyro4.rate}
    temperature: gyro4.temp
    temperature_offset_c: 1.4
    mounting: [+z, +x, +y]
    bias_flicker: 0.0052            # deg/s (19 deg/h)
    bias_random_walk: 0.0060        # deg/s/sqrt(s)
    # g_sensitivity: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]   # deg/s per g, optional
  acc1:
    kind: accel
    model: SCC1300-D02
    channels: {x: acc1.x, y: acc1.y, z: acc1.z}
    temperature: acc1.temp
    temperature_offset_c: 1.5
    mounting: [+x, +y, +z]        # same module as gyro1
    lever_arm_m: [0.02, 0.02, 0.03]
    bias_flicker: 0.00026           # g
    bias_random_walk: 0.00030       # g/sqrt(s)
  acc2:
    kind: accel
    model: SCC1300-D02
    channels: {x: acc2.x, y: acc2.y, z: acc2.z}
    temperature: acc2.temp
    temperature_offset_c: 1.2
    mounting: [+y, -x, +z]        # a 90-degree turn about z
    lever_arm_m: [-0.02, 0.02, 0.03]
    bias_flicker: 0.00026           # g
    bias_random_walk: 0.00030       # g/sqrt(s)
  acc3:
    kind: accel
    model: SCC1300-D04
    channels: {x: acc3.x, y: acc3.y, z: acc3.z}
    temperature: acc3.temp
    temperature_offset_c: 1.8
    mounting: [+y, +z, +x]
    lever_arm_m: [-0.02, -0.02, 0.03]
    bias_flicker: 0.00044
    bias_random_walk: 0.00050
  acc4:
    kind: accel
    model: SCC1300-D02
    channels: {x: acc4.x, y: acc4.y, z: acc4.z}
    temperature: acc4.temp
    temperature_offset_c: 1.4
    mounting: [+z, +x, +y]
    lever_arm_m: [0.02, -0.02, 0.03]
    bias_flicker: 0.00026           # g
    bias_random_walk: 0.00030       # g/sqrt(s)
