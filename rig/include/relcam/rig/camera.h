#pragma once
// The Camera interface: stills on demand, taken after a given time (so that frames exposed
// while the head was still moving are never used), with the locked exposure reported back.

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/rig/clock.h"

namespace relcam::rig {

enum class PixelFormat {
  kRgb8,   ///< packed 8-bit R, G, B rows, top row first (sRGB-encoded); stored as PNG
  kMjpeg,  ///< one JPEG image as the camera sent it; stored unchanged as .jpg
};
[[nodiscard]] std::string_view pixelFormatName(PixelFormat f);

/// Exposure as locked for the whole panorama and read back from the device.
struct Exposure {
  double time_us = 10000.0;         ///< exposure time, microseconds
  double gain = 1.0;                ///< analogue gain, linear
  double white_balance_k = 5500.0;  ///< white balance temperature, kelvin
};

struct Frame {
  int width = 0;
  int height = 0;
  PixelFormat format = PixelFormat::kRgb8;
  std::vector<std::uint8_t> data;
  Clock::TimePoint exposure_start{};  ///< start of exposure, on the camera's Clock
  Exposure exposure;
  std::uint64_t sequence = 0;  ///< frame counter since open
};

/// The camera as configured, for capture.json "camera".
struct CameraInfo {
  std::string driver;
  std::string device;
  int width = 0;
  int height = 0;
  double hfov_deg = 0.0;  ///< nominal lens field of view, until calibrated
  double vfov_deg = 0.0;
  PixelFormat format = PixelFormat::kRgb8;
  Exposure exposure;
  [[nodiscard]] nlohmann::json toJson() const;
};

class Camera {
 public:
  virtual ~Camera() = default;
  /// Opens the device and locks the exposure (a no-op when open).
  virtual Expected<void> open() = 0;
  virtual void close() = 0;
  [[nodiscard]] virtual CameraInfo info() const = 0;
  /// The first frame whose exposure starts at or after `not_before`; older (stale) frames are
  /// dropped by timestamp, not by count.
  virtual Expected<Frame> capture(Clock::TimePoint not_before) = 0;
};

}  // namespace relcam::rig
