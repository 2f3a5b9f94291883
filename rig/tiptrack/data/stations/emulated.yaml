# The built-in emulated station: every device served by the emulated world (rig/emulators) on its real
# transport. Ports are left out: the world assigns them when it starts (pseudo-terminals, the slcan adapter).
# Same drivers and settings as the bench (bench-example.yaml), so the harness code is the same.
name: emulated
emulated: true

imu:
  driver: mip            # mip | gx1 (the emulator serves both; gx1 on a second pty)
  baudrate: 115200
  timeout_s: 1.0

turntable:
  driver: esp300
  baudrate: 19200
  axes:
    1: {max_velocity_dps: 300}                          # azimuth: continuous (slip ring)
    2: {min_deg: -90, max_deg: 90, max_velocity_dps: 300}  # tilt

chamber:
  driver: watlow_f4
  baudrate: 19200
  address: 1
  limits: {min_c: -40, max_c: 130, max_ramp_c_per_min: 5}
  safe_ambient_c: 23

stage:
  driver: canopen
  interface: slcan
  bitrate: 500000
  axes:
    x: {node_id: 1, min_m: 0.0, max_m: 0.3}
    y: {node_id: 2, min_m: 0.0, max_m: 0.3}
    z: {node_id: 3, min_m: 0.0, max_m: 0.3}

cameras:
  driver: aravis         # addresses come from the emulated cameras when they are served

geometry:
  rig: thesis            # a rig preset (tiptrack.vision.rig_presets) or `calibration: file.yaml`

emulator:
  step_ms: 50
  quiet_step_ms: 1000  # one long step while nothing moves or streams (a soak's dwell); 0 = off
  serve_gx1: true
