# A real head: hobby servos on a Pololu Micro Maestro (native USB, libusb) and a UVC webcam.
# Install config/70-relcam.rules so the daemon's group (plugdev) may open the Maestro.
# Measure us_per_unit for your servos (or calibrate the rig); the values below are a typical
# 270-degree pan servo and a 180-degree tilt servo.
name: maestro-uvc

mount:
  driver: maestro
  settle_ms: 400
  maestro:
    serial: "00123456"      # iSerialNumber (lsusb -v -d 1ffb:); "" = the only Maestro attached
    model: micro6           # micro6 | mini12 | mini18 | mini24
    serial_timeout_ms: 2000 # dead-man switch: servos go home if the daemon stops talking
    transfer_timeout_ms: 5000
  axes:
    pan:
      channel: 0
      pulse_at_zero_us: 1500
      us_per_unit: 7.4074   # 500..2500 us over 270 degrees
      min: -135
      max: 135
      min_pulse_us: 500
      max_pulse_us: 2500
      max_speed: 60
      max_accel: 120
      park: 0
      home: 0
    tilt:
      channel: 1
      pulse_at_zero_us: 1500
      us_per_unit: -11.111  # this servo turns the other way
      min: -90
      max: 90
      min_pulse_us: 490
      max_pulse_us: 2510
      max_speed: 60
      max_accel: 120
      park: -90
      home: 0

camera:
  driver: v4l2
  width: 1280
  height: 720
  hfov_deg: 70
  exposure:
    time_us: 20000
    gain: 1.0
    white_balance_k: 5000
  v4l2:
    device: /dev/v4l/by-id/usb-046d_HD_Pro_Webcam_C920-video-index0
    pixel_format: mjpeg
