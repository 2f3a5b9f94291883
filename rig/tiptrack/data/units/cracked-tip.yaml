# A cracked tip: the stylus moved 1.5 mm along the tool axis from the drawing (and the drawn build); the tip
# calibration must find the IMU's axial lever arm off the vision tip-to-marker length plus the drawing's marker
# offset (tip.imu_vs_vision.axial_length, limit 1 mm).
name: cracked-tip
description: the tool's tip 1.5 mm further along the tool axis than built
base: drawn
tip:
  offset_change_m: [0.0, 0.0, 0.0015]
