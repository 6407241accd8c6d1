# Simulated fork-arm head and camera: the default rig. The head runs the real Maestro driver
# over a simulated Micro Maestro; the camera renders a synthetic scene (docs/rig.md).
name: sim-forkarm

mount:
  driver: sim               # sim | maestro
  settle_ms: 300            # mechanical settling after the pulse reaches its target
  poll_ms: 20               # position polling while moving
  approach_deg: 1.0         # approach every shot from below (backlash settles one way)
  maestro:
    model: micro6           # the controller the simulator emulates
  sim:
    backlash_deg: 0.1       # total play per axis
    noise_deg: 0.02         # 1-sigma pointing noise (a seeded hash of the position)
    seed: 1
  axes:
    pan:                    # yaw, positive turning right (docs/conventions.md)
      channel: 0
      pulse_at_zero_us: 1500
      us_per_unit: 5.5556   # a 360-degree winch servo: 500..2500 us over -180..180 deg
      min: -180
      max: 180
      min_pulse_us: 490
      max_pulse_us: 2510
      max_speed: 180        # deg/s
      max_accel: 720        # deg/s^2
      park: 0
      home: 0
    tilt:                   # pitch, positive looking up
      channel: 1
      pulse_at_zero_us: 1500
      us_per_unit: 11.111   # 180-degree servo: 500..2500 us over -90..90 deg
      min: -90
      max: 90
      min_pulse_us: 490
      max_pulse_us: 2510
      max_speed: 180
      max_accel: 720
      park: -90             # camera pointing down
      home: 0

camera:
  driver: sim               # sim | v4l2
  width: 640
  height: 480
  hfov_deg: 60
  exposure:
    time_us: 10000
    gain: 1.0
    white_balance_k: 5500
  sim:
    frame_interval_ms: 33
