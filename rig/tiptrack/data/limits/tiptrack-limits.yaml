# TipTrack product limits: every limit the production run judges a tool's measurements by.
#
# Per phase, per measurement name: unit (the one the phase computes it in; any other is refused), low and high
# (a number, or null for no limit on that side), marginal (a band inside each limit in the measurement's unit:
# a value within it passes as MARGINAL; null: none) and a one-line description. Braces in a name stand for a part
# the phase fills in ({axis}: x, y, z; {pair}: an off-diagonal pair such as xy; {run}: a trial run such as
# "planar 20 fps"; {angle}, {target}: a set point); one entry covers them all.
#
# Change a limit here, raise the version, and every record names the version and this file's SHA-256.
# `tiptrack limits` lists the file; `tiptrack run --limits FILE` runs with another one. The file is refused if a
# measurement is missing or unknown, a unit is wrong, or low is above high (docs/production-run.md, "Limits").
version: "1.2"  # 1.2: the thermal cycle's limits (thermal_cycle); 1.1: registration.centre_tip_sigma high 0.03 -> 0.04 mm
description: TipTrack tool with a 3DM-GX1-class IMU, on the two-axis table, chamber, reference stage and cameras

phases:
  table_check:
    "table axis {axis} at {angle} deg: position error":
      unit: deg
      high: 0.01
      marginal: 0.002
      description: the table axis' read-back position against the commanded angle
    "IMU z rate at constant azimuth rate: error":
      unit: deg/s
      high: 1.5
      marginal: 0.3
      description: the IMU's mean z rate against the table's constant azimuth rate (turn-on bias and scale, 3 sigma)
    "IMU samples missing":
      unit: ""
      high: 0
      description: samples the IMU stream lost during the check

  chamber_steps:
    "chamber at {target} degC: PV error":
      unit: degC
      high: 0.5
      marginal: 0.1
      description: the chamber's process value against the set point once stable
    "steps missing":
      unit: ""
      high: 0
      description: set points of the step test not completed

  imu_noise:
    imu_noise.gyro.white_noise_density.{axis}:
      unit: deg/sqrt(h)
      high: 5.25
      marginal: 1.05
      description: angle random walk from the Allan deviation at rest; 1.5 times the 3DM-GX1's 3.5 deg/sqrt(h)
    imu_noise.accel.white_noise_density.{axis}:
      unit: mg/sqrt(Hz)
      high: 0.6
      marginal: 0.12
      description: velocity random walk from the Allan deviation at rest; 1.5 times the 3DM-GX1's 0.4 mg/sqrt(Hz)
    imu_noise.samples_missing:
      unit: ""
      high: 0
      description: samples the IMU stream lost during the static recording

  imu_calibration:
    imu_cal.accel.scale_factor.{axis}:
      unit: ppm
      low: -20000
      high: 20000
      description: accelerometer scale-factor error (4 sigma of the unit class' 0.5 %); outside it the unit is faulty
    imu_cal.accel.bias.{axis}:
      unit: mg
      low: -30
      high: 30
      description: accelerometer bias at the reference temperature; outside it the unit is faulty
    imu_cal.accel.misalignment.{pair}:
      unit: deg
      low: -1.0
      high: 1.0
      description: accelerometer axis misalignment (each off-diagonal term)
    imu_cal.accel.rls_vs_batch:
      unit: sigma
      high: 0.01
      description: the recursive (RLS) and batch solutions of the accelerometers agree, in batch sigmas
    imu_cal.gyro.scale_factor.{axis}:
      unit: ppm
      low: -20000
      high: 20000
      description: gyro scale-factor error (4 sigma of the unit class' 0.5 %); outside it the unit is faulty
    imu_cal.gyro.bias.{axis}:
      unit: deg/s
      low: -1.5
      high: 1.5
      description: gyro bias at the reference temperature; outside it the unit is faulty
    imu_cal.gyro.misalignment.{pair}:
      unit: deg
      low: -1.0
      high: 1.0
      description: gyro axis misalignment (each off-diagonal term)
    imu_cal.gyro.rls_vs_batch:
      unit: sigma
      high: 0.01
      description: the recursive (RLS) and batch solutions of the gyros agree, in batch sigmas
    imu_cal.holdout.accel_rms:
      unit: mg
      high: 1.0
      marginal: 0.2
      description: calibrated accelerometer residual RMS on the hold-out orientations
    imu_cal.holdout.gyro_rms:
      unit: deg/s
      high: 0.1
      marginal: 0.02
      description: calibrated gyro residual RMS on the hold-out rates

  thermal_soak:
    thermal_soak.temperature_span:
      unit: degC
      low: 30
      description: the temperature span the soak's steps cover (the temperature model needs at least 30 degC)
    thermal_soak.gyro.bias_residual_rms:
      unit: deg/s
      high: 0.06
      marginal: 0.012
      description: gyro bias RMS over the steps after temperature compensation (twice the bias instability)
    thermal_soak.accel.bias_residual_rms:
      unit: mg
      high: 0.6
      marginal: 0.12
      description: accelerometer bias RMS over the steps after temperature compensation (twice the bias instability)

  thermal_ramp:
    thermal_ramp.temperature_span:
      unit: degC
      low: 30
      description: the temperature span the ramp's slices cover (the temperature model needs at least 30 degC)
    thermal_ramp.gyro.bias_residual_rms:
      unit: deg/s
      high: 0.06
      marginal: 0.012
      description: gyro bias RMS over the slices after temperature compensation (twice the bias instability)
    thermal_ramp.accel.bias_residual_rms:
      unit: mg
      high: 0.6
      marginal: 0.12
      description: accelerometer bias RMS over the slices after temperature compensation (twice the bias instability)

  thermal_cycle:
    thermal_cycle.temperature_span:
      unit: degC
      low: 76
      description: the temperature span the cycle's slices cover (-20..60 degC, 2 degC short at each end at most)
    thermal_cycle.gyro.bias_residual_rms:
      unit: deg/s
      high: 0.06
      marginal: 0.012
      description: gyro bias RMS over the slices after temperature compensation (twice the bias instability)
    thermal_cycle.accel.bias_residual_rms:
      unit: mg
      high: 0.6
      marginal: 0.12
      description: accelerometer bias RMS over the slices after temperature compensation (twice the bias instability)
    thermal_cycle.gyro.bias_uncertainty_fraction:
      unit: ""
      high: 0.10
      marginal: 0.02
      description: the compensated gyro bias' expanded uncertainty (k = 2, the fit's covariance, largest over the span) over its uncompensated spread
    thermal_cycle.accel.bias_uncertainty_fraction:
      unit: ""
      high: 0.10
      marginal: 0.02
      description: the compensated accelerometer bias' expanded uncertainty (k = 2) over its uncompensated spread
    thermal_cycle.gyro.scale_uncertainty_fraction:
      unit: ""
      high: 0.10
      marginal: 0.02
      description: the compensated gyro scale factor's expanded uncertainty (k = 2) over its uncompensated spread
    thermal_cycle.accel.scale_uncertainty_fraction:
      unit: ""
      high: 0.10
      marginal: 0.02
      description: the compensated accelerometer scale factor's expanded uncertainty (k = 2) over its uncompensated spread
    thermal_cycle.gyro.misalignment_sigma_max.{pair}:
      unit: deg
      high: 0.005
      marginal: 0.001
      description: standard uncertainty of the gyro misalignment's temperature model (xy, yz, zx), largest over the span; half the ambient limit
    thermal_cycle.accel.misalignment_sigma_max.{pair}:
      unit: deg
      high: 0.01
      marginal: 0.002
      description: standard uncertainty of the accelerometer misalignment's temperature model, largest over the span; the ambient limit (its slices carry the unit's wander)

  tip_calibration:
    tip.imu.sigma_{axis}:
      unit: mm
      high: 0.5
      marginal: 0.1
      description: standard uncertainty of the IMU's tip-offset estimate per body axis
    tip.vision.sphere_residual_rms:
      unit: mm
      high: 1.0
      marginal: 0.2
      description: RMS residual of the tip marker's sphere fit about the pivot
    tip.vision.sphere_centre_vs_tip_marker:
      unit: mm
      high: 1.0
      marginal: 0.2
      description: the sphere fit's centre against the tip marker's mean position
    tip.vision.pivot_vs_surveyed_divot_in_sigma:
      unit: sigma
      high: 3.0
      marginal: 0.6
      description: the vision pivot's distance from the surveyed divot over sqrt(3) times their combined sigma per axis
    tip.imu_vs_vision.axial_length:
      unit: mm
      low: -1.0
      high: 1.0
      marginal: 0.2
      description: the IMU's axial tip offset against the vision tip-to-marker length plus the drawing's marker offset
    tip.imu_vs_vision.axial_length_in_sigma:
      unit: sigma
      low: -3.0
      high: 3.0
      marginal: 0.6
      description: that axial agreement over its combined sigma

  registration:
    registration.tip_residual_rms:
      unit: mm
      high: 0.1
      marginal: 0.02
      description: the inlier poses' tip residual RMS (the tracker's static error)
    registration.centre_tip_sigma:
      unit: mm
      high: 0.04
      marginal: 0.008
      description: the registration's part of the reference's tip uncertainty at the workspace centre (k = 1)
    registration.poses:
      unit: ""
      low: 8
      description: stage poses the registration is fitted to
    registration.rejected_fraction:
      unit: ""
      high: 0.25
      description: fraction of the poses rejected as outliers; more and the registration is not trusted

  accuracy_trial:
    trial.{run}.tip_rms:
      unit: mm
      high: 1.0
      description: tip position RMS error against the stage's encoders (ISO 14253-1 with the reference's U); the alarm bound
    trial.{run}.attitude_rms:
      unit: deg
      high: 1.0
      description: attitude RMS error against the stage's encoders (ISO 14253-1 with the reference's U); the alarm bound
    trial.{run}.static_gravity_error:
      unit: mg
      low: -3.0
      high: 3.0
      marginal: 0.9
      description: the calibrated mean specific force at rest minus local gravity (a 1 % scale error is 10 mg)
    trial.gyro_scale_{axis}_vs_reference:
      unit: "%"
      low: -0.5
      high: 0.5
      marginal: 0.15
      description: the gyros' scale against the stage's rotation, pooled over the runs; widened to 3 sigma of the estimate
    trial.lever_arm_{axis}_vs_reference:
      unit: mm
      low: -0.5
      high: 0.5
      marginal: 0.15
      description: the tip calibration's lever arm against the accelerometers', pooled; widened to 3 sigma of the estimate

  static_accuracy:
    static.rms:
      unit: mm
      low: null
      high: null
      description: static tip error RMS over the grid; not a product limit of this tool (a line sets high to judge it)
