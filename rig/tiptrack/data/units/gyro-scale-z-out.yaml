# An out-of-tolerance gyro scale factor: z's true scale-factor error 30000 ppm (3 %), six times the spec's
# 5000 ppm sigma and past the limits file's +-20000 ppm; the IMU calibration must estimate it and fail it.
name: gyro-scale-z-out
description: the gyro's z scale factor 30000 ppm off (3 %), far outside the spec's 5000 ppm sigma
base: drawn
gyro:
  scale_factor_ppm: {z: 30000}
