#pragma once
// The capture set (docs/capture-set.md): a directory with capture.json and one image per shot.
// Written shot by shot: the image goes to disk atomically first, then capture.json is rewritten
// atomically with the shot's record, so after a crash every recorded shot has its image and an
// image without a record is simply shot again on resume.

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "relcam/common/error.h"
#include "relcam/rig/camera.h"
#include "relcam/rig/capture_plan.h"
#include "relcam/rig/mount.h"

namespace relcam::rig {

inline constexpr int kCaptureSetSchemaVersion = 1;
inline constexpr const char* kCaptureSetFormat = "relcam.capture-set";
inline constexpr const char* kCaptureJson = "capture.json";
/// Upper bounds when reading (untrusted input).
inline constexpr std::size_t kMaxCaptureJsonBytes = 64u << 20;
inline constexpr std::size_t kMaxImageBytes = 512u << 20;
inline constexpr std::size_t kMaxShots = 100000;

struct ShotRecord {
  std::size_t index = 0;  ///< the plan's shot index
  std::size_t stop = 0;
  std::string file;  ///< image file name inside the directory
  MountPose commanded;
  MountPose reported;
  std::optional<MountPose> truth;  ///< simulator ground truth, when known
  Exposure exposure;
  std::string time;    ///< UTC, ISO 8601 with milliseconds and "Z"
  std::string sha256;  ///< lower-case hex of the image file's bytes
  int width = 0;
  int height = 0;
  std::uint64_t frame_sequence = 0;
};

struct CaptureSet {
  int schema_version = kCaptureSetSchemaVersion;
  std::string created;
  bool complete = false;
  nlohmann::json rig;             ///< the rig as configured
  nlohmann::json camera;          ///< CameraInfo::toJson()
  nlohmann::json plan;            ///< CapturePlan::toJson()
  std::vector<ShotRecord> shots;  ///< ascending index
};

/// Reads and validates capture.json; with `verify_images`, checks every image's SHA-256.
[[nodiscard]] Expected<CaptureSet> readCaptureSet(const std::filesystem::path& dir,
                                                  bool verify_images = true);

[[nodiscard]] std::string sha256Hex(std::span<const std::uint8_t> bytes);

/// Encodes a frame for its file: PNG for kRgb8 (OpenCV imgcodecs), the JPEG bytes unchanged for
/// kMjpeg. `extension` receives ".png" or ".jpg".
[[nodiscard]] Expected<std::vector<std::uint8_t>> encodeFrame(const Frame& frame,
                                                              std::string& extension);

class CaptureSetWriter {
 public:
  /// What resuming found.
  struct ResumeReport {
    bool resumed = false;
    std::size_t kept = 0;
    std::vector<std::string> dropped;  ///< records whose image was missing or corrupt
  };

  /// Creates the directory and an empty capture.json, or resumes an existing set when
  /// `resume` is true: the stored rig, camera and plan must equal the given ones, and records
  /// whose image is missing or fails its SHA-256 are dropped (to be shot again).
  static Expected<CaptureSetWriter> open(const std::filesystem::path& dir, nlohmann::json rig,
                                         nlohmann::json camera, nlohmann::json plan,
                                         std::chrono::system_clock::time_point now, bool resume);

  [[nodiscard]] bool has(std::size_t index) const;
  [[nodiscard]] const CaptureSet& set() const { return set_; }
  [[nodiscard]] const ResumeReport& resumeReport() const { return report_; }
  [[nodiscard]] const std::filesystem::path& dir() const { return dir_; }

  /// Writes the image, then the record. `record` supplies everything but file, sha256, width
  /// and height, which are filled in.
  Expected<ShotRecord> write(ShotRecord record, const Frame& frame);
  /// Marks the set complete.
  Expected<void> finish();

 private:
  Expected<void> save() const;

  std::filesystem::path dir_;
  CaptureSet set_;
  ResumeReport report_;
};

[[nodiscard]] nlohmann::json toJson(const CaptureSet& set);

}  // namespace relcam::rig
