# A dead gyro axis: y reads exactly 0 whatever the motion; the IMU calibration must catch it (y's scale factor
# comes out near -100 %). Its white noise is 0, which the noise phase's upper limits do not refuse.
name: dead-gyro-y
description: the gyro's y axis dead (its increments read 0)
base: drawn
gyro:
  dead_axis: y
