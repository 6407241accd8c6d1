# The simulated head with the physically modelled scene camera (docs/rig.md "Scene camera"):
# a distorting lens, an 8 mm optical-centre offset and small axis errors, a room of near objects,
# vignetting and sensor noise. Captures write ground-truth.json next to capture.json, for
# testing calibration (issue 5) against known truth.
name: sim-forkarm-scene

mount:
  driver: sim               # sim | maestro
  settle_ms: 300            # mechanical settling after the pulse reaches its target
  poll_ms: 20               # position polling while moving
  approach_deg: 0           # > 0: approach every shot from below (backlash settles one way;
                            # a resumed capture is then byte-identical, docs/rig.md)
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
    dolly:                  # optional: a rail that carries the whole head (jobs' capture.stops_mm)
      channel: 2
      pulse_at_zero_us: 1500
      us_per_unit: 1.0      # a linear servo: 1000..2000 us over -500..500 mm
      min: -500
      max: 500
      min_pulse_us: 990
      max_pulse_us: 2010
      max_speed: 100        # mm/s
      max_accel: 200        # mm/s^2
      park: 0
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
    scene:
      lens:                     # the TRUE lens; fx, fy, cx, cy default to hfov_deg and the centre
        model: brown-conrady    # brown-conrady | fisheye
        k1: -0.18
        k2: 0.04
        p1: 0.0006
        p2: -0.0004
      kinematics:               # the TRUE head (rig/kinematics.h); every key optional
        pan_axis_tilt_deg: [0.05, -0.03]
        tilt_axis_offset_mm: 1.5
        tilt_axis_nonorthogonality_deg: 0.2
        camera_offset_mm: [8, 0, 3]
        camera_mount_deg: [0.3, -0.2, 0.5]
        pan_servo: {offset_deg: 0.15, scale: 1.002, quadratic_per_deg: 0}
        tilt_servo: {offset_deg: -0.1, scale: 0.998, quadratic_per_deg: 0}
      dolly_direction: [1, 0, 0]  # the rail in the world frame: forward, along yaw 0
      near: room                # room | none
      samples_per_axis: 2       # antialiasing: 2 x 2 per pixel
      vignetting: {cos_power: 4, poly: [0, 0, 0]}
      noise: {read: 0.002, shot: 0.0004, seed: 1}
      motion_blur: {pan_deg: 0, tilt_deg: 0, samples: 16}
      threads: 0                # 0 = all cores
