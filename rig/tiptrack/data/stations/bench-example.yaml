# An example hardware station: the same drivers as the emulated station, on real ports.
# Copy it, set the ports of your bench, and pass it with `--station FILE`.
name: bench-example
emulated: false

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
  bitrate: 500000
  axes:
    x: {node_id: 1, min_m: 0.0, max_m: 0.3}
    y: {node_id: 2, min_m: 0.0, max_m: 0.3}
    z: {node_id: 3, min_m: 0.0, max_m: 0.3}

cameras:
  driver: aravis
  addresses: [192.168.10.11, 192.168.10.12, 192.168.10.13, 192.168.10.14]

geometry:
  rig: thesis            # or `calibration: rig-calibration.yaml` (relative to this file)
