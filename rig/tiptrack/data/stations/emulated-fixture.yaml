# The built-in emulated station with a multi-slot IMU fixture on the rate table (`tiptrack run --batch`):
# the emulated station's devices and settings (emulated.yaml), and eight slots on a ring of 0.12 m radius on the
# table's inner platform. Each slot's unit has its own seed (spawned from the station seed), its own
# pseudo-terminal and the table's motion at its own lever arm.
name: emulated-fixture
emulated: true
station_id: EMU-STATION-1
fixture_id: EMU-FIXTURE-8   # the eight-slot fixture

product:
  part_number: TT-100
  revision: A

calibration:
  stage: {certificate: EMU-CAL-STAGE, due: 2099-12-31}
  turntable: {certificate: EMU-CAL-TABLE, due: 2099-12-31}
  chamber: {certificate: EMU-CAL-CHAMBER, due: 2099-12-31}
  cameras: {certificate: EMU-CAL-CAMERAS, due: 2099-12-31}

imu:
  driver: mip            # every slot's unit speaks MIP on its own pty
  baudrate: 115200
  timeout_s: 1.0

turntable:
  driver: esp300
  baudrate: 19200
  axes:
    1: {max_velocity_dps: 300}
    2: {min_deg: -90, max_deg: 90, max_velocity_dps: 300}

chamber:
  driver: watlow_f4
  baudrate: 19200
  address: 1
  limits: {min_c: -40, max_c: 130, max_ramp_c_per_min: 5}
  safe_ambient_c: 23

stage:
  driver: canopen
  interface: slcan
  bitrate: 1000000
  axes:
    x: {node_id: 1, min_m: 0.0, max_m: 0.3}
    y: {node_id: 2, min_m: 0.0, max_m: 0.3}
    z: {node_id: 3, min_m: 0.0, max_m: 0.3}
    roll: {node_id: 4, kind: rotary, counts_per_rev: 4194304, min_deg: -35, max_deg: 35, velocity_deg_s: 90,
           acceleration_deg_s2: 900, bandwidth_hz: 40}
    pitch: {node_id: 5, kind: rotary, counts_per_rev: 4194304, min_deg: -35, max_deg: 35, velocity_deg_s: 90,
            acceleration_deg_s2: 900, bandwidth_hz: 40}
  sync: {period_ms: 5, producer: node, producer_node: 1}
  certificate:
    positioning_ppm: {nominal: 0, sigma: 5}
    straightness_um: {nominal: 0, sigma: 1}
    squareness_urad: {nominal: 0, sigma: 10}
    angular_urad: {nominal: 0, sigma: 10}
    index_ppm: {nominal: 0, sigma: 20}
    wobble_urad: {nominal: 0, sigma: 10}
    axis_offset_um: {nominal: 0, sigma: 5}
  wrist: {centre_offset_m: [0.0, 0.0, 0.0]}

cameras:
  driver: aravis

geometry:
  rig: thesis

emulator:
  step_ms: 50
  quiet_step_ms: 1000
  serve_gx1: false

slots:                    # lever arms (m) from the table axes' intersection, inner-platform axes
  - {name: "1", lever_arm_m: [0.12, 0.0, 0.0]}
  - {name: "2", lever_arm_m: [0.0849, 0.0849, 0.0]}
  - {name: "3", lever_arm_m: [0.0, 0.12, 0.0]}
  - {name: "4", lever_arm_m: [-0.0849, 0.0849, 0.0]}
  - {name: "5", lever_arm_m: [-0.12, 0.0, 0.0]}
  - {name: "6", lever_arm_m: [-0.0849, -0.0849, 0.0]}
  - {name: "7", lever_arm_m: [0.0, -0.12, 0.0]}
  - {name: "8", lever_arm_m: [0.0849, -0.0849, 0.0]}
