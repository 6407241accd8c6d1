#include "relcam/rig/v4l2_camera.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <linux/videodev2.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "relcam/rig/capture_plan.h"

namespace relcam::rig {

V4l2Camera::V4l2Camera(V4l2Io& io, Clock& clock, V4l2CameraOptions options)
    : io_(io), clock_(clock), options_(std::move(options)) {}

V4l2Camera::~V4l2Camera() { close(); }

Error V4l2Camera::sysError(std::string_view what, int err) const {
  std::string hint;
  if (err == ENODEV) hint = "; the camera was unplugged, it is reopened on the next capture";
  if (err == ENOENT) hint = "; is it plugged in?";
  if (err == EACCES && what.starts_with("open")) hint = "; join group video";
  return Error{ErrorCode::kIo, fmt::format("camera {}: {}{}", options_.device, what, hint), err};
}

Expected<void> V4l2Camera::setControl(std::uint32_t id, int value, std::string_view name) {
  v4l2_control c{id, value};
  if (int r = io_.ioctl(fd_, VIDIOC_S_CTRL, &c); r < 0) {
    return std::unexpected(sysError(fmt::format("setting {} = {} failed", name, value), -r));
  }
  v4l2_control back{id, 0};
  if (int r = io_.ioctl(fd_, VIDIOC_G_CTRL, &back); r < 0) {
    return std::unexpected(sysError(fmt::format("reading {} back failed", name), -r));
  }
  if (back.value != value) {
    return fail(ErrorCode::kUnsupported, fmt::format("camera {}: {} reads back {} after setting {}",
                                                     options_.device, name, back.value, value));
  }
  return {};
}

Expected<void> V4l2Camera::open() {
  if (fd_ >= 0) return {};
  const int fd = io_.open(options_.device.c_str(), O_RDWR | O_NONBLOCK);
  if (fd == -ENOTTY) {
    // Not retried: the configuration names something that is not a camera.
    return fail(ErrorCode::kUnsupported,
                fmt::format("camera {}: not a V4L2 video device (a character device of major "
                            "81); camera.v4l2.device names the camera's /dev/video node or its "
                            "/dev/v4l/by-id link",
                            options_.device),
                ENOTTY);
  }
  if (fd < 0) return std::unexpected(sysError("open failed", -fd));
  fd_ = fd;
  auto fail_close = [&](Error e) -> Expected<void> {
    close();
    return std::unexpected(std::move(e));
  };
  v4l2_capability cap{};
  if (int r = io_.ioctl(fd_, VIDIOC_QUERYCAP, &cap); r < 0) {
    return fail_close(sysError("QUERYCAP failed", -r));
  }
  const std::uint32_t caps =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) != 0 ? cap.device_caps : cap.capabilities;
  if ((caps & V4L2_CAP_VIDEO_CAPTURE) == 0 || (caps & V4L2_CAP_STREAMING) == 0) {
    return fail_close(Error{ErrorCode::kUnsupported,
                            fmt::format("camera {}: not a streaming video capture node (a UVC "
                                        "metadata node?)",
                                        options_.device),
                            0});
  }
  v4l2_format f{};
  f.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  f.fmt.pix.width = static_cast<std::uint32_t>(options_.width);
  f.fmt.pix.height = static_cast<std::uint32_t>(options_.height);
  f.fmt.pix.pixelformat = options_.mjpeg ? V4L2_PIX_FMT_MJPEG : V4L2_PIX_FMT_YUYV;
  f.fmt.pix.field = V4L2_FIELD_NONE;
  if (int r = io_.ioctl(fd_, VIDIOC_S_FMT, &f); r < 0) {
    return fail_close(sysError("S_FMT failed", -r));
  }
  if (f.fmt.pix.width != static_cast<std::uint32_t>(options_.width) ||
      f.fmt.pix.height != static_cast<std::uint32_t>(options_.height) ||
      f.fmt.pix.pixelformat != (options_.mjpeg ? V4L2_PIX_FMT_MJPEG : V4L2_PIX_FMT_YUYV)) {
    return fail_close(
        Error{ErrorCode::kUnsupported,
              fmt::format("camera {}: asked for {}x{} {}, the device offers {}x{} {:.4}",
                          options_.device, options_.width, options_.height,
                          options_.mjpeg ? "MJPG" : "YUYV", f.fmt.pix.width, f.fmt.pix.height,
                          std::string(reinterpret_cast<const char*>(&f.fmt.pix.pixelformat), 4)),
              0});
  }
  // Manual controls, in the order UVC accepts (auto modes off first).
  const int exposure_100us =
      std::max(1, static_cast<int>(std::lround(options_.exposure.time_us / 100.0)));
  for (const auto& [id, value, name] :
       {std::tuple{V4L2_CID_EXPOSURE_AUTO, static_cast<int>(V4L2_EXPOSURE_MANUAL), "EXPOSURE_AUTO"},
        std::tuple{V4L2_CID_EXPOSURE_AUTO_PRIORITY, 0, "EXPOSURE_AUTO_PRIORITY"},
        std::tuple{V4L2_CID_EXPOSURE_ABSOLUTE, exposure_100us, "EXPOSURE_ABSOLUTE"},
        std::tuple{V4L2_CID_AUTO_WHITE_BALANCE, 0, "AUTO_WHITE_BALANCE"},
        std::tuple{V4L2_CID_WHITE_BALANCE_TEMPERATURE,
                   static_cast<int>(std::lround(options_.exposure.white_balance_k)),
                   "WHITE_BALANCE_TEMPERATURE"}}) {
    if (auto r = setControl(id, value, name); !r) return fail_close(r.error());
  }
  v4l2_requestbuffers req{};
  req.count = static_cast<std::uint32_t>(options_.buffers);
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (int r = io_.ioctl(fd_, VIDIOC_REQBUFS, &req); r < 0) {
    return fail_close(sysError("REQBUFS failed", -r));
  }
  if (req.count < 2) {
    return fail_close(Error{ErrorCode::kIo,
                            fmt::format("camera {}: only {} buffers", options_.device, req.count),
                            ENOMEM});
  }
  for (std::uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = i;
    if (int r = io_.ioctl(fd_, VIDIOC_QUERYBUF, &b); r < 0) {
      return fail_close(sysError("QUERYBUF failed", -r));
    }
    int err = 0;
    void* p = io_.mmap(b.length, fd_, static_cast<off_t>(b.m.offset), &err);
    if (p == nullptr) return fail_close(sysError("mmap failed", err));
    maps_.push_back({p, b.length});
    if (int r = io_.ioctl(fd_, VIDIOC_QBUF, &b); r < 0) {
      return fail_close(sysError("QBUF failed", -r));
    }
  }
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (int r = io_.ioctl(fd_, VIDIOC_STREAMON, &type); r < 0) {
    return fail_close(sysError("STREAMON failed", -r));
  }
  return {};
}

void V4l2Camera::close() {
  if (fd_ < 0) return;
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  (void)io_.ioctl(fd_, VIDIOC_STREAMOFF, &type);  // may be ENODEV after an unplug
  for (const auto& m : maps_) io_.munmap(m.addr, m.length);
  maps_.clear();
  io_.close(fd_);
  fd_ = -1;
}

CameraInfo V4l2Camera::info() const {
  CameraInfo i;
  i.driver = "v4l2";
  i.device = options_.device;
  i.width = options_.width;
  i.height = options_.height;
  i.hfov_deg = options_.hfov_deg;
  i.vfov_deg = verticalFov(options_.hfov_deg, options_.width, options_.height);
  i.format = options_.mjpeg ? PixelFormat::kMjpeg : PixelFormat::kRgb8;
  i.exposure = options_.exposure;
  return i;
}

Expected<void> V4l2Camera::requeue(std::uint32_t index) {
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  b.index = index;
  if (int r = io_.ioctl(fd_, VIDIOC_QBUF, &b); r < 0) {
    return std::unexpected(sysError("QBUF failed", -r));
  }
  return {};
}

Expected<Frame> V4l2Camera::capture(Clock::TimePoint not_before) {
  if (fd_ < 0) return std::unexpected(sysError("not open", EBADF));
  auto teardown = [&](Error e) -> Expected<Frame> {
    close();
    return std::unexpected(std::move(e));
  };
  const auto deadline = clock_.now() + options_.capture_timeout;
  for (;;) {
    const auto now = clock_.now();
    if (now >= deadline) {
      return teardown(sysError(
          fmt::format(
              "no usable frame within {} ms (stalled camera); it is reopened on the "
              "next capture",
              std::chrono::duration_cast<std::chrono::milliseconds>(options_.capture_timeout)
                  .count()),
          ETIMEDOUT));
    }
    const auto left_ms = std::chrono::ceil<std::chrono::milliseconds>(deadline - now).count();
    short revents = 0;
    const int pr = io_.poll(fd_, POLLIN, &revents, static_cast<int>(left_ms));
    if (pr < 0) return teardown(sysError("poll failed", -pr));
    if ((revents & (POLLERR | POLLHUP | POLLNVAL)) != 0) {
      return teardown(sysError("device went away (POLLERR/POLLHUP)", ENODEV));
    }
    if (pr == 0) continue;  // the deadline check above ends the wait
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    const int dr = io_.ioctl(fd_, VIDIOC_DQBUF, &b);
    if (dr == -EAGAIN) continue;
    if (dr < 0) return teardown(sysError("DQBUF failed", -dr));
    const Clock::TimePoint stamp(std::chrono::seconds(b.timestamp.tv_sec) +
                                 std::chrono::microseconds(b.timestamp.tv_usec));
    const auto* data = static_cast<const std::uint8_t*>(maps_.at(b.index).addr);
    bool usable = (b.flags & V4L2_BUF_FLAG_ERROR) == 0 && b.bytesused > 0;
    if (usable && options_.mjpeg) {
      usable = b.bytesused >= 4 && data[0] == 0xFF && data[1] == 0xD8 &&
               data[b.bytesused - 2] == 0xFF && data[b.bytesused - 1] == 0xD9;
    }
    if (usable && !options_.mjpeg) {
      usable = b.bytesused >= static_cast<std::uint32_t>(options_.width * options_.height * 2);
    }
    if (!usable || stamp < not_before) {
      (usable ? stale_ : corrupt_)++;
      if (auto r = requeue(b.index); !r) return teardown(r.error());
      continue;
    }
    Frame f;
    f.width = options_.width;
    f.height = options_.height;
    f.exposure_start = stamp;
    f.exposure = options_.exposure;
    f.sequence = b.sequence;
    if (options_.mjpeg) {
      f.format = PixelFormat::kMjpeg;
      f.data.assign(data, data + b.bytesused);
    } else {
      f.format = PixelFormat::kRgb8;
      const cv::Mat yuyv(options_.height, options_.width, CV_8UC2, const_cast<std::uint8_t*>(data));
      cv::Mat rgb;
      cv::cvtColor(yuyv, rgb, cv::COLOR_YUV2RGB_YUYV);
      f.data.assign(rgb.data, rgb.data + rgb.total() * rgb.elemSize());
    }
    if (auto r = requeue(b.index); !r) return teardown(r.error());
    return f;
  }
}

}  // namespace relcam::rig
