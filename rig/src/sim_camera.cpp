#include "relcam/rig/sim_camera.h"

#include <algorithm>
#include <cerrno>
#include <cmath>

#include "relcam/common/sphere.h"
#include "relcam/rig/capture_plan.h"

namespace relcam::rig {

std::string_view pixelFormatName(PixelFormat f) {
  switch (f) {
    case PixelFormat::kRgb8: return "rgb8";
    case PixelFormat::kMjpeg: return "mjpeg";
  }
  return "rgb8";
}

nlohmann::json CameraInfo::toJson() const {
  return {{"driver", driver},
          {"device", device},
          {"width", width},
          {"height", height},
          {"hfov_deg", hfov_deg},
          {"vfov_deg", vfov_deg},
          {"pixel_format", pixelFormatName(format)},
          {"exposure",
           {{"time_us", exposure.time_us},
            {"gain", exposure.gain},
            {"white_balance_k", exposure.white_balance_k}}}};
}

Eigen::Vector3f defaultEnvironment(const Eigen::Vector3d& d) {
  const YawPitch yp = yawPitchFromDirection(d);
  const int cy = static_cast<int>(std::floor(radToDeg(yp.yaw) / 15.0));
  const int cp = static_cast<int>(std::floor(radToDeg(yp.pitch) / 15.0));
  const float checker = ((cy + cp) & 1) != 0 ? 1.0f : 0.6f;
  const Eigen::Vector3f base(static_cast<float>(0.5 + 0.5 * d.x()),
                             static_cast<float>(0.5 + 0.5 * d.y()),
                             static_cast<float>(0.5 + 0.5 * d.z()));
  return 0.85f * checker * base;
}

namespace {
std::uint8_t toSrgb8(float linear) {
  const float c = std::clamp(linear, 0.0f, 1.0f);
  const float s = c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
  return static_cast<std::uint8_t>(std::lround(s * 255.0f));
}
}  // namespace

SimCamera::SimCamera(Clock& clock, SimCameraOptions options, Environment environment,
                     std::function<MountPose()> attitude)
    : clock_(clock),
      options_(options),
      env_(environment ? std::move(environment) : Environment(defaultEnvironment)),
      attitude_(std::move(attitude)) {}

void SimCamera::setFaults(std::vector<SimFault> faults) {
  std::scoped_lock lock(mutex_);
  faults_ = std::move(faults);
  // at_capture 0: the camera is not plugged in when the rig is built.
  for (const SimFault& f : faultsAt(faults_, 0)) {
    if (f.kind != SimFault::Kind::kUnplug) continue;
    plugged_ = false;
    open_ = false;
    replug_at_.reset();
    if (f.duration) replug_at_ = clock_.now() + *f.duration;
  }
}

void SimCamera::replugIfDueLocked() {
  if (!plugged_ && replug_at_ && clock_.now() >= *replug_at_) {
    plugged_ = true;
    replug_at_.reset();
  }
}

Expected<void> SimCamera::open() {
  std::scoped_lock lock(mutex_);
  replugIfDueLocked();
  if (!plugged_) return fail(ErrorCode::kIo, "sim camera: no device (unplugged)", ENODEV);
  if (open_) return {};
  open_ = true;
  ++opens_;
  sequence_ = 0;
  stream_start_ = clock_.now();
  return {};
}

void SimCamera::close() {
  std::scoped_lock lock(mutex_);
  open_ = false;
}

CameraInfo SimCamera::info() const {
  CameraInfo i;
  i.driver = "sim";
  i.device = "sim";
  i.width = options_.width;
  i.height = options_.height;
  i.hfov_deg = options_.hfov_deg;
  i.vfov_deg = verticalFov(options_.hfov_deg, options_.width, options_.height);
  i.format = PixelFormat::kRgb8;
  i.exposure = options_.exposure;
  return i;
}

Frame SimCamera::render(double yaw_deg, double pitch_deg) const {
  Frame f;
  f.width = options_.width;
  f.height = options_.height;
  f.format = PixelFormat::kRgb8;
  f.exposure = options_.exposure;
  f.data.resize(static_cast<std::size_t>(f.width) * static_cast<std::size_t>(f.height) * 3);
  const Eigen::Matrix3d r = cameraToWorld(degToRad(yaw_deg), degToRad(pitch_deg), 0.0);
  // Pixel (i, j) centre; camera frame x forward, y left, z up: u grows right, v grows down.
  const double fpx = 0.5 * f.width / std::tan(degToRad(options_.hfov_deg / 2));
  const double cx = 0.5 * f.width, cy = 0.5 * f.height;
  const float scale = static_cast<float>(options_.exposure.time_us * options_.exposure.gain /
                                         options_.reference_exposure_us);
  std::size_t k = 0;
  for (int j = 0; j < f.height; ++j) {
    for (int i = 0; i < f.width; ++i) {
      const Eigen::Vector3d cam(1.0, -((i + 0.5) - cx) / fpx, -((j + 0.5) - cy) / fpx);
      const Eigen::Vector3f c = scale * env_((r * cam).normalized());
      f.data[k++] = toSrgb8(c.x());
      f.data[k++] = toSrgb8(c.y());
      f.data[k++] = toSrgb8(c.z());
    }
  }
  return f;
}

Expected<Frame> SimCamera::capture(Clock::TimePoint not_before) {
  std::uint64_t seq = 0;
  Clock::TimePoint start{};
  {
    std::scoped_lock lock(mutex_);
    for (const SimFault& f : faultsAt(faults_, ++captures_)) {
      if (f.kind == SimFault::Kind::kStall) {
        stall_ += f.count;
      } else if (f.kind == SimFault::Kind::kUnplug) {
        plugged_ = false;
        if (f.duration) {
          replug_at_ = clock_.now() + *f.duration;
        } else {
          replug_at_.reset();
        }
      }
    }
    replugIfDueLocked();
    if (!plugged_) {
      open_ = false;
      return fail(ErrorCode::kIo, "sim camera: no device (unplugged)", ENODEV);
    }
    if (!open_) return fail(ErrorCode::kIo, "sim camera: not open", EBADF);
    if (stall_ > 0) {
      --stall_;
      clock_.sleepFor(options_.capture_timeout);
      return fail(ErrorCode::kIo, "sim camera: no frame within the capture timeout (stalled)",
                  ETIMEDOUT);
    }
    // Frames start every frame_interval from the stream start; skip those begun too early.
    const auto since = std::max(not_before, clock_.now()) - stream_start_;
    const auto n = (since + options_.frame_interval - Clock::Duration(1)) / options_.frame_interval;
    start = stream_start_ + n * options_.frame_interval;
    seq = static_cast<std::uint64_t>(n);
    sequence_ = seq;
  }
  // Wait until the frame has been exposed and read out.
  const auto exposure = std::chrono::duration_cast<Clock::Duration>(
      std::chrono::duration<double, std::micro>(options_.exposure.time_us));
  const auto ready = start + std::max(exposure, options_.frame_interval);
  if (clock_.now() < ready) clock_.sleepFor(ready - clock_.now());
  const MountPose pose = attitude_ ? attitude_() : MountPose{};
  Frame f = renderer_ ? renderer_(pose, options_.exposure) : render(pose.pan_deg, pose.tilt_deg);
  f.exposure_start = start;
  f.sequence = seq;
  return f;
}

void SimCamera::unplug() {
  std::scoped_lock lock(mutex_);
  plugged_ = false;
  open_ = false;
  replug_at_.reset();
}

void SimCamera::replug() {
  std::scoped_lock lock(mutex_);
  plugged_ = true;
}

void SimCamera::stallNext(int n) {
  std::scoped_lock lock(mutex_);
  stall_ = n;
}

}  // namespace relcam::rig
