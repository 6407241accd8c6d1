#pragma once
// The V4L2 camera driver (raw ioctls through V4l2Io; shared/hardware.md section 2).
//
// open(): open the stable path O_RDWR | O_NONBLOCK, QUERYCAP (device_caps: video capture and
// streaming), S_FMT and read back (a device that adjusts the mode is refused), lock the
// controls in the order UVC accepts - EXPOSURE_AUTO = manual before EXPOSURE_ABSOLUTE,
// EXPOSURE_AUTO_PRIORITY = 0, AUTO_WHITE_BALANCE = 0 before WHITE_BALANCE_TEMPERATURE - and
// read each back, REQBUFS (MMAP), QUERYBUF + mmap, QBUF all, STREAMON.
// capture(not_before): poll + DQBUF until a buffer whose start-of-exposure timestamp is at or
// after not_before (stale frames are requeued: dropped by time, not by count); buffers flagged
// ERROR, empty, or (MJPEG) without SOI/EOI markers are requeued too. A per-capture watchdog
// (capture_timeout) fails with ETIMEDOUT; ENODEV, POLLERR or POLLHUP fail with ENODEV. Either
// way the driver tears everything down (munmap, close), and the next capture reopens and
// re-applies format and controls (a replugged camera comes back configured).
// Timestamps are CLOCK_MONOTONIC, the Clock's steady time (SystemClock: steady_clock).
// MJPEG frames are kept as the camera sent them; YUYV is converted to RGB (OpenCV).

#include <cstdint>
#include <string>
#include <vector>

#include "relcam/rig/camera.h"
#include "relcam/rig/v4l2_io.h"

namespace relcam::rig {

struct V4l2CameraOptions {
  std::string device;  ///< stable path, e.g. /dev/v4l/by-id/...-video-index0
  int width = 640;
  int height = 480;
  bool mjpeg = true;  ///< false: YUYV
  double hfov_deg = 60.0;
  Exposure exposure;
  int buffers = 4;
  Clock::Duration capture_timeout = std::chrono::seconds(2);
};

class V4l2Camera final : public Camera {
 public:
  /// `io` and `clock` must outlive the camera.
  V4l2Camera(V4l2Io& io, Clock& clock, V4l2CameraOptions options);
  ~V4l2Camera() override;
  V4l2Camera(const V4l2Camera&) = delete;
  V4l2Camera& operator=(const V4l2Camera&) = delete;

  Expected<void> open() override;
  void close() override;
  [[nodiscard]] CameraInfo info() const override;
  Expected<Frame> capture(Clock::TimePoint not_before) override;

  /// Frames requeued as stale / corrupt since open.
  [[nodiscard]] int staleDropped() const { return stale_; }
  [[nodiscard]] int corruptDropped() const { return corrupt_; }

 private:
  struct Mapped {
    void* addr = nullptr;
    std::size_t length = 0;
  };
  Error sysError(std::string_view what, int err) const;
  Expected<void> setControl(std::uint32_t id, int value, std::string_view name);
  Expected<void> requeue(std::uint32_t index);

  V4l2Io& io_;
  Clock& clock_;
  V4l2CameraOptions options_;
  int fd_ = -1;
  std::vector<Mapped> maps_;
  int stale_ = 0;
  int corrupt_ = 0;
};

}  // namespace relcam::rig
