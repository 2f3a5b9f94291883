# The built-in emulated station: every device served by the emulated world (rig/emulators) on its real
# transport. Ports are left out: the world assigns them when it starts (pseudo-terminals, the slcan adapter).
# Same drivers and settings as the bench (bench-example.yaml), so the harness code is the same.
name: emulated
emulated: true
station_id: EMU-STATION-1   # the station's asset id (records and the results database carry it)
fixture_id: EMU-FIXTURE-1   # the tool fixture's asset id

product:                    # what a run tests unless --part-number / --revision say otherwise
  part_number: TT-100
  revision: A

calibration:                # each instrument's calibration certificate and its due date: a run refuses to start
  stage: {certificate: EMU-CAL-STAGE, due: 2099-12-31}          # on a lapsed one (the emulated instruments'
  turntable: {certificate: EMU-CAL-TABLE, due: 2099-12-31}      # certificates are far in the future)
  chamber: {certificate: EMU-CAL-CHAMBER, due: 2099-12-31}
  cameras: {certificate: EMU-CAL-CAMERAS, due: 2099-12-31}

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
  bitrate: 1000000        # 200 Hz x (SYNC + 5 RPDO + 5 TPDO): 1.1 ms of each 5 ms SYNC period at 1 Mbit/s
  axes:
    x: {node_id: 1, min_m: 0.0, max_m: 0.3}
    y: {node_id: 2, min_m: 0.0, max_m: 0.3}
    z: {node_id: 3, min_m: 0.0, max_m: 0.3}
    roll: {node_id: 4, kind: rotary, counts_per_rev: 4194304, min_deg: -35, max_deg: 35, velocity_deg_s: 90,
           acceleration_deg_s2: 900, bandwidth_hz: 40}      # the wrist: roll about the stage's x axis,
    pitch: {node_id: 5, kind: rotary, counts_per_rev: 4194304, min_deg: -35, max_deg: 35, velocity_deg_s: 90,
            acceleration_deg_s2: 900, bandwidth_hz: 40}     # then pitch about the rolled y axis
  sync: {period_ms: 5, producer: node, producer_node: 1}    # cyclic synchronous streaming: x's drive makes SYNC; 5 ms puts every other SYNC on a 100 Hz IMU sample (docs/decisions.md)
  certificate:              # the stage's calibration certificate: what is left after the maker's corrections (k=1)
    positioning_ppm: {nominal: 0, sigma: 5}
    straightness_um: {nominal: 0, sigma: 1}
    squareness_urad: {nominal: 0, sigma: 10}
    angular_urad: {nominal: 0, sigma: 10}
    index_ppm: {nominal: 0, sigma: 20}
    wobble_urad: {nominal: 0, sigma: 10}
    axis_offset_um: {nominal: 0, sigma: 5}
  wrist: {centre_offset_m: [0.0, 0.0, 0.0]}                # where roll and pitch cross, from the carriage point

cameras:
  driver: aravis         # addresses come from the emulated cameras when they are served

geometry:
  rig: thesis            # a rig preset (tiptrack.vision.rig_presets) or `calibration: file.yaml`

emulator:
  step_ms: 50
  quiet_step_ms: 1000  # one long step while nothing moves or streams (a soak's dwell); 0 = off
  serve_gx1: true
