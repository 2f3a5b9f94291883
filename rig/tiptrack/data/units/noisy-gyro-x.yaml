# A noisy gyro axis: x's white noise (angle random walk) at five times the spec's density; the IMU noise phase
# must fail it.
name: noisy-gyro-x
description: the gyro's x axis with five times the spec's white-noise density
base: drawn
gyro:
  noise_density_scale: {x: 5.0}
