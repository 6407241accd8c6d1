#include "relcam/rig/capture_set.h"

#include <fmt/format.h>
#include <openssl/evp.h>

#include <algorithm>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>

#include "relcam/common/atomic_file.h"

namespace relcam::rig {

namespace fs = std::filesystem;
using nlohmann::json;

std::string sha256Hex(std::span<const std::uint8_t> bytes) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  if (EVP_Digest(bytes.data(), bytes.size(), md, &len, EVP_sha256(), nullptr) != 1) return {};
  std::string hex;
  for (unsigned int i = 0; i < len; ++i) hex += fmt::format("{:02x}", md[i]);
  return hex;
}

Expected<std::vector<std::uint8_t>> encodeFrame(const Frame& frame, std::string& extension) {
  if (frame.format == PixelFormat::kMjpeg) {
    extension = ".jpg";
    return frame.data;
  }
  const std::size_t need =
      static_cast<std::size_t>(frame.width) * static_cast<std::size_t>(frame.height) * 3;
  if (frame.width <= 0 || frame.height <= 0 || frame.data.size() != need) {
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("frame {}x{} has {} bytes, expected {}", frame.width, frame.height,
                            frame.data.size(), need));
  }
  extension = ".png";
  // OpenCV wants BGR; the wrapper does not copy, so convert into a new matrix.
  const cv::Mat rgb(frame.height, frame.width, CV_8UC3,
                    const_cast<std::uint8_t*>(frame.data.data()));
  cv::Mat bgr(frame.height, frame.width, CV_8UC3);
  const int from_to[] = {0, 2, 1, 1, 2, 0};
  cv::mixChannels(&rgb, 1, &bgr, 1, from_to, 3);
  std::vector<std::uint8_t> out;
  try {
    if (!cv::imencode(".png", bgr, out, {cv::IMWRITE_PNG_COMPRESSION, 1})) {
      return fail(ErrorCode::kIo, "PNG encoding failed");
    }
  } catch (const cv::Exception& e) {
    return fail(ErrorCode::kIo, fmt::format("PNG encoding failed: {}", e.what()));
  }
  return out;
}

namespace {

json poseJson(const MountPose& p) {
  json j{{"pan_deg", p.pan_deg}, {"tilt_deg", p.tilt_deg}};
  if (p.dolly_mm) j["dolly_mm"] = *p.dolly_mm;
  return j;
}

MountPose poseFromJson(const json& j) {
  MountPose p{j.at("pan_deg").get<double>(), j.at("tilt_deg").get<double>(), std::nullopt};
  if (j.contains("dolly_mm")) p.dolly_mm = j.at("dolly_mm").get<double>();
  return p;
}

json shotJson(const ShotRecord& s) {
  json j{{"index", s.index},
         {"stop", s.stop},
         {"file", s.file},
         {"commanded", poseJson(s.commanded)},
         {"reported", poseJson(s.reported)},
         {"exposure",
          {{"time_us", s.exposure.time_us},
           {"gain", s.exposure.gain},
           {"white_balance_k", s.exposure.white_balance_k}}},
         {"time", s.time},
         {"sha256", s.sha256},
         {"width", s.width},
         {"height", s.height},
         {"frame_sequence", s.frame_sequence}};
  if (s.truth) j["truth"] = poseJson(*s.truth);
  return j;
}

bool safeFileName(const std::string& f) {
  if (f.empty() || f.size() > 255 || f == "." || f == "..") return false;
  if (f == kCaptureJson || f.front() == '.') return false;
  return std::all_of(f.begin(), f.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' ||
           c == '_' || c == '.';
  });
}

Expected<CaptureSet> parseSet(const json& j, const std::string& where) {
  CaptureSet s;
  try {
    if (j.at("format").get<std::string>() != kCaptureSetFormat) {
      return fail(ErrorCode::kCorrupt,
                  fmt::format("{}: \"format\" is not \"{}\"", where, kCaptureSetFormat));
    }
    s.schema_version = j.at("schema_version").get<int>();
    if (s.schema_version != kCaptureSetSchemaVersion) {
      return fail(ErrorCode::kUnsupported,
                  fmt::format("{}: schema version {} (this build reads {})", where,
                              s.schema_version, kCaptureSetSchemaVersion));
    }
    s.created = j.at("created").get<std::string>();
    s.complete = j.at("complete").get<bool>();
    s.rig = j.at("rig");
    s.camera = j.at("camera");
    s.plan = j.at("plan");
    const auto& shots = j.at("shots");
    if (!shots.is_array() || shots.size() > kMaxShots) {
      return fail(ErrorCode::kCorrupt, fmt::format("{}: \"shots\" is not an array of at most {} "
                                                   "records",
                                                   where, kMaxShots));
    }
    std::set<std::size_t> seen;
    std::set<std::string> files;
    for (const auto& e : shots) {
      ShotRecord r;
      r.index = e.at("index").get<std::size_t>();
      r.stop = e.at("stop").get<std::size_t>();
      r.file = e.at("file").get<std::string>();
      r.commanded = poseFromJson(e.at("commanded"));
      r.reported = poseFromJson(e.at("reported"));
      if (e.contains("truth")) r.truth = poseFromJson(e.at("truth"));
      const auto& x = e.at("exposure");
      r.exposure = {x.at("time_us").get<double>(), x.at("gain").get<double>(),
                    x.at("white_balance_k").get<double>()};
      r.time = e.at("time").get<std::string>();
      r.sha256 = e.at("sha256").get<std::string>();
      r.width = e.at("width").get<int>();
      r.height = e.at("height").get<int>();
      r.frame_sequence = e.value("frame_sequence", std::uint64_t{0});
      if (!safeFileName(r.file)) {
        return fail(ErrorCode::kCorrupt,
                    fmt::format("{}: shot {}: file name '{}' is not a plain file name", where,
                                r.index, r.file));
      }
      if (r.sha256.size() != 64 || !std::all_of(r.sha256.begin(), r.sha256.end(), [](char c) {
            return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
          })) {
        return fail(
            ErrorCode::kCorrupt,
            fmt::format("{}: shot {}: sha256 is not 64 lower-case hex digits", where, r.index));
      }
      if (!seen.insert(r.index).second || !files.insert(r.file).second) {
        return fail(ErrorCode::kCorrupt,
                    fmt::format("{}: shot {} (file {}) is recorded twice", where, r.index, r.file));
      }
      s.shots.push_back(std::move(r));
    }
    std::sort(s.shots.begin(), s.shots.end(),
              [](const ShotRecord& a, const ShotRecord& b) { return a.index < b.index; });
  } catch (const json::exception& e) {
    return fail(ErrorCode::kCorrupt, fmt::format("{}: {}", where, e.what()));
  }
  return s;
}

Expected<void> verifyImage(const fs::path& dir, const ShotRecord& r) {
  auto bytes = readFile(dir / r.file, kMaxImageBytes);
  if (!bytes) return std::unexpected(bytes.error());
  const std::string got = sha256Hex(std::span<const std::uint8_t>(
      reinterpret_cast<const std::uint8_t*>(bytes->data()), bytes->size()));
  if (got != r.sha256) {
    return fail(ErrorCode::kCorrupt, fmt::format("{}: SHA-256 {} does not match the record's {}",
                                                 (dir / r.file).string(), got, r.sha256));
  }
  return {};
}

}  // namespace

json toJson(const CaptureSet& s) {
  json shots = json::array();
  for (const auto& r : s.shots) shots.push_back(shotJson(r));
  return json{{"format", kCaptureSetFormat},
              {"schema_version", s.schema_version},
              {"created", s.created},
              {"complete", s.complete},
              {"rig", s.rig},
              {"camera", s.camera},
              {"plan", s.plan},
              {"shots", std::move(shots)}};
}

Expected<CaptureSet> readCaptureSet(const fs::path& dir, bool verify_images) {
  const fs::path file = dir / kCaptureJson;
  auto text = readFile(file, kMaxCaptureJsonBytes);
  if (!text) return std::unexpected(text.error());
  json j = json::parse(*text, nullptr, false);
  if (j.is_discarded()) {
    return fail(ErrorCode::kCorrupt, fmt::format("{}: not valid JSON", file.string()));
  }
  auto s = parseSet(j, file.string());
  if (!s) return s;
  if (verify_images) {
    for (const auto& r : s->shots) {
      if (auto v = verifyImage(dir, r); !v) return std::unexpected(v.error());
    }
  }
  return s;
}

Expected<CaptureSetWriter> CaptureSetWriter::open(const fs::path& dir, json rig, json camera,
                                                  json plan,
                                                  std::chrono::system_clock::time_point now,
                                                  bool resume) {
  CaptureSetWriter w;
  w.dir_ = dir;
  std::error_code ec;
  const bool exists = fs::exists(dir / kCaptureJson, ec);
  if (exists) {
    if (!resume) {
      return fail(ErrorCode::kInvalidArgument,
                  fmt::format("{} already holds a capture set; resume it or pick a new directory",
                              dir.string()));
    }
    auto old = readCaptureSet(dir, false);
    if (!old) return std::unexpected(old.error());
    for (const auto& [name, mine, theirs] :
         {std::tuple{"rig", &rig, &old->rig}, std::tuple{"camera", &camera, &old->camera},
          std::tuple{"plan", &plan, &old->plan}}) {
      // Compare after a JSON round trip so that number formatting cannot differ.
      if (json::parse(mine->dump()) != *theirs) {
        return fail(ErrorCode::kInvalidArgument,
                    fmt::format("{}: the capture set was made with a different {}; resume it "
                                "with the same configuration or pick a new directory",
                                dir.string(), name));
      }
    }
    w.set_ = std::move(*old);
    w.set_.complete = false;
    w.report_.resumed = true;
    std::vector<ShotRecord> kept;
    for (auto& r : w.set_.shots) {
      if (auto v = verifyImage(dir, r); !v) {
        w.report_.dropped.push_back(fmt::format("shot {}: {}", r.index, v.error().describe()));
        continue;
      }
      kept.push_back(std::move(r));
    }
    w.set_.shots = std::move(kept);
    w.report_.kept = w.set_.shots.size();
    if (!w.report_.dropped.empty()) {
      if (auto r = w.save(); !r) return std::unexpected(r.error());
    }
    return w;
  }
  fs::create_directories(dir, ec);
  if (ec) {
    return fail(ErrorCode::kIo, fmt::format("cannot create {}: {}", dir.string(), ec.message()),
                ec.value());
  }
  w.set_.created = formatUtc(now);
  w.set_.rig = json::parse(rig.dump());
  w.set_.camera = json::parse(camera.dump());
  w.set_.plan = json::parse(plan.dump());
  if (auto r = w.save(); !r) return std::unexpected(r.error());
  return w;
}

bool CaptureSetWriter::has(std::size_t index) const {
  return std::any_of(set_.shots.begin(), set_.shots.end(),
                     [&](const ShotRecord& r) { return r.index == index; });
}

Expected<void> CaptureSetWriter::save() const {
  return writeFileAtomic(dir_ / kCaptureJson, toJson(set_).dump(2) + "\n");
}

Expected<ShotRecord> CaptureSetWriter::write(ShotRecord record, const Frame& frame) {
  std::string ext;
  auto bytes = encodeFrame(frame, ext);
  if (!bytes) return std::unexpected(bytes.error());
  record.file = fmt::format("shot-{:05d}{}", record.index, ext);
  record.sha256 = sha256Hex(*bytes);
  record.width = frame.width;
  record.height = frame.height;
  record.frame_sequence = frame.sequence;
  if (auto r =
          writeFileAtomic(dir_ / record.file,
                          std::span<const std::byte>(
                              reinterpret_cast<const std::byte*>(bytes->data()), bytes->size()));
      !r) {
    return std::unexpected(r.error());
  }
  auto& shots = set_.shots;
  std::erase_if(shots, [&](const ShotRecord& r) { return r.index == record.index; });
  const auto at = std::lower_bound(shots.begin(), shots.end(), record.index,
                                   [](const ShotRecord& r, std::size_t i) { return r.index < i; });
  shots.insert(at, record);
  if (auto r = save(); !r) {
    std::erase_if(shots, [&](const ShotRecord& s) { return s.index == record.index; });
    return std::unexpected(r.error());
  }
  return record;
}

Expected<void> CaptureSetWriter::finish() {
  set_.complete = true;
  return save();
}

}  // namespace relcam::rig
