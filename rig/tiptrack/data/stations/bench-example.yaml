# An example hardware station: the same drivers as the emulated station, on real ports.
# Copy it, set the ports of your bench, and pass it with `--station FILE`.
name: bench-example
emulated: false
station_id: TT-STATION-001  # the station's asset id (records and the results database carry it)
fixture_id: TT-FIXTURE-001  # the tool fixture's asset id

product:                    # what a run tests unless --part-number / --revision say otherwise
  part_number: TT-100
  revision: A

calibration:                # each instrument's calibration certificate (its id) and the date it is due; a run
  stage: {certificate: CAL-2026-0101, due: 2027-06-30}          # refuses to start once one has lapsed
  turntable: {certificate: CAL-2026-0102, due: 2027-06-30}
  chamber: {certificate: CAL-2026-0103, due: 2027-03-31}
  cameras: {certificate: CAL-2026-0104, due: 2027-06-30}

imu:
  driver: mip            # or gx1 for the thesis' 3DM-GX1 (baudrate 38400)
  port: /dev/ttyUSB0
  baudrate: 115200

turntable:
  driver: esp300
  port: /dev/ttyUSB1
  baudrate: 19200
  axes:
    1: {max_velocity_dps: 300}
    2: {min_deg: -90, max_deg: 90, max_velocity_dps: 300}

chamber:
  driver: watlow_f4
  port: /dev/ttyUSB2
  baudrate: 19200
  address: 1
  limits: {min_c: -40, max_c: 85, max_ramp_c_per_min: 3}
  safe_ambient_c: 23

stage:
  driver: canopen
  interface: slcan       # a USB-CAN adapter in slcan mode; `socketcan` with port: can0 also works
  port: /dev/ttyACM0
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
  driver: aravis
  addresses: [192.168.10.11, 192.168.10.12, 192.168.10.13, 192.168.10.14]

geometry:
  rig: thesis            # or `calibration: rig-calibration.yaml` (relative to this file)
