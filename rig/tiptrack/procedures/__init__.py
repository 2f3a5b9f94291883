"""Production procedures: IMU calibration on the rate table (imu_calibration), thermal soak and ramp
(thermal). Each phase entry point takes the station, a config and a progress callable
``progress(phase_fraction, message)`` and returns a result with ``to_record()``."""
